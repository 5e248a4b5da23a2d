/* mocap.h: the umbrella header of libmocap. Include this, or the module
 * headers you need. */
#ifndef MOCAP_MOCAP_H
#define MOCAP_MOCAP_H

#include "mocap/export.h"
#include "mocap/status.h"
#include "mocap/alloc.h"
#include "mocap/vec3.h"
#include "mocap/quat.h"
#include "mocap/body.h"
#include "mocap/table.h"
#include "mocap/recording.h"
#include "mocap/detect.h"
#include "mocap/preint.h"
#include "mocap/sim.h"
#include "mocap/angles.h"
#include "mocap/anatomy.h"
#include "mocap/problem.h"
#include "mocap/terms.h"
#include "mocap/gn.h"
#include "mocap/ceres_bridge.h"
#include "mocap/estimator.h"
#include "mocap/compare.h"
#include "mocap/import.h"
#include "mocap/bvh.h"
#include "mocap/opensim.h"
#include "mocap/evaluate.h"
#include "mocap/calib.h"
#include "mocap/allan.h"
#include "mocap/filter.h"

#define MOCAP_VERSION_STRING "0.1.0"

#endif
