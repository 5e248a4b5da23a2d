/* export.h: the MOCAP_API visibility macro. The library is built with hidden
 * symbol visibility; only declarations marked MOCAP_API are exported. */
#ifndef MOCAP_EXPORT_H
#define MOCAP_EXPORT_H

#if defined(MOCAP_BUILDING_LIBRARY) && defined(__GNUC__)
#define MOCAP_API __attribute__((visibility("default")))
#else
#define MOCAP_API
#endif

#ifdef __cplusplus
#define MOCAP_BEGIN_DECLS extern "C" {
#define MOCAP_END_DECLS }
#else
#define MOCAP_BEGIN_DECLS
#define MOCAP_END_DECLS
#endif

#endif
