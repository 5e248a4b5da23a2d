/* two_body.h: the smallest body with a joint (a pelvis and one thigh, two
 * sensors), as a JSON text, for the Check tests (test_util.c's
 * tu_two_body_json) and the fuzz harnesses, which do not link Check. */
#ifndef MOCAP_TESTS_TWO_BODY_H
#define MOCAP_TESTS_TWO_BODY_H

#define TU_TWO_BODY_JSON \
  "{\"name\": \"two\", \"segments\": [{\"name\": \"pelvis\"}, {\"name\": \"r_upper_leg\"}],\n" \
  " \"joints\": [{\"name\": \"r_hip\", \"parent\": \"pelvis\", \"child\": \"r_upper_leg\",\n" \
  "   \"parent_offset\": [0, -0.08, 0], \"child_offset\": [0, 0, 0], \"type\": \"ball\"}],\n" \
  " \"sensors\": [{\"name\": \"pelvis_imu\", \"segment\": \"pelvis\", \"offset\": [0, 0, 0],\n" \
  "   \"orientation\": [1, 0, 0, 0]},\n" \
  "  {\"name\": \"r_upper_leg_imu\", \"segment\": \"r_upper_leg\", \"offset\": [0, 0, -0.2],\n" \
  "   \"orientation\": [1, 0, 0, 0]}]}\n"

#endif
