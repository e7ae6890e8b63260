// Messaging probe: a limb controller's per-tick DDS traffic in C against rcl, without the
// control law (built and run by scripts/bench_rate_c_probes.py; measurement only, not part of
// the package).
// Subscribes /limbs/state and /limbs/reference (reliable, depth 10), and for every state
// publishes /limb_<i>/command: a pre-encoded JointState template with the state's stamp.
#include <rcl/rcl.h>
#include <rcl/error_handling.h>
#include <rmw/rmw.h>
#include <rosidl_runtime_c/message_type_support_struct.h>
#include <sensor_msgs/msg/joint_state.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static volatile sig_atomic_t stop = 0;
static void on_signal(int s) { (void)s; stop = 1; }

#define CHECK(x) do { rcl_ret_t r_ = (x); if (r_ != RCL_RET_OK) { \
  fprintf(stderr, "%s failed: %s\n", #x, rcl_get_error_string().str); return 1; } } while (0)

int main(int argc, char **argv) {
  if (argc < 3) { fprintf(stderr, "usage: probe LIMB TEMPLATE.bin\n"); return 2; }
  int limb = atoi(argv[1]);
  FILE *f = fopen(argv[2], "rb");
  if (!f) { perror("template"); return 2; }
  static uint8_t tmpl[512];
  size_t tlen = fread(tmpl, 1, sizeof tmpl, f);
  fclose(f);
  signal(SIGINT, on_signal);
  signal(SIGTERM, on_signal);

  rcl_allocator_t alloc = rcl_get_default_allocator();
  rcl_init_options_t io = rcl_get_zero_initialized_init_options();
  CHECK(rcl_init_options_init(&io, alloc));
  rcl_context_t ctx = rcl_get_zero_initialized_context();
  CHECK(rcl_init(0, NULL, &io, &ctx));
  rcl_node_t node = rcl_get_zero_initialized_node();
  rcl_node_options_t no = rcl_node_get_default_options();
  char name[32];
  snprintf(name, sizeof name, "probe_%d", limb);
  CHECK(rcl_node_init(&node, name, "", &ctx, &no));
  const rosidl_message_type_support_t *ts =
    ROSIDL_GET_MSG_TYPE_SUPPORT(sensor_msgs, msg, JointState);
  rmw_qos_profile_t qos = rmw_qos_profile_default;  // reliable, keep last 10, volatile
  qos.depth = 10;

  rcl_subscription_t state = rcl_get_zero_initialized_subscription();
  rcl_subscription_options_t so = rcl_subscription_get_default_options();
  so.qos = qos;
  CHECK(rcl_subscription_init(&state, &node, ts, "/limbs/state", &so));
  rcl_subscription_t ref = rcl_get_zero_initialized_subscription();
  CHECK(rcl_subscription_init(&ref, &node, ts, "/limbs/reference", &so));
  rcl_publisher_t pub = rcl_get_zero_initialized_publisher();
  rcl_publisher_options_t po = rcl_publisher_get_default_options();
  po.qos = qos;
  char topic[32];
  snprintf(topic, sizeof topic, "/limb_%d/command", limb);
  CHECK(rcl_publisher_init(&pub, &node, ts, topic, &po));

  rcl_wait_set_t ws = rcl_get_zero_initialized_wait_set();
  CHECK(rcl_wait_set_init(&ws, 1, 0, 0, 0, 0, 0, &ctx, alloc));
  rcl_serialized_message_t in = rmw_get_zero_initialized_serialized_message();
  rcl_serialized_message_t junk = rmw_get_zero_initialized_serialized_message();
  rcl_serialized_message_t out = rmw_get_zero_initialized_serialized_message();
  if (rmw_serialized_message_init(&in, 1024, &alloc) || rmw_serialized_message_init(&junk, 1024, &alloc)
      || rmw_serialized_message_init(&out, 512, &alloc)) return 1;
  memcpy(out.buffer, tmpl, tlen);
  out.buffer_length = tlen;
  long states = 0;
  struct timespec c0;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c0);
  while (!stop) {
    CHECK(rcl_wait_set_clear(&ws));
    CHECK(rcl_wait_set_add_subscription(&ws, &state, NULL));
    rcl_ret_t w = rcl_wait(&ws, RCL_MS_TO_NS(100));
    if (w == RCL_RET_TIMEOUT) continue;
    if (w != RCL_RET_OK) break;
    rmw_message_info_t info;
    while (rcl_take_serialized_message(&state, &in, &info, NULL) == RCL_RET_OK) {
      // the references that arrived meanwhile (polled, as the Python controller does)
      while (rcl_take_serialized_message(&ref, &junk, &info, NULL) == RCL_RET_OK) {}
      memcpy(out.buffer + 4, in.buffer + 4, 8);  // header.stamp of the state
      CHECK(rcl_publish_serialized_message(&pub, &out, NULL));
      states++;
    }
  }
  struct timespec c1;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c1);
  double cpu = (c1.tv_sec - c0.tv_sec) + 1e-9 * (c1.tv_nsec - c0.tv_nsec);
  fprintf(stderr, "probe %d: %ld states, %.3f s CPU, %.1f us per state\n", limb, states, cpu,
          states ? 1e6 * cpu / states : 0.0);
  rcl_publisher_fini(&pub, &node);
  rcl_subscription_fini(&ref, &node);
  rcl_subscription_fini(&state, &node);
  rcl_node_fini(&node);
  rcl_shutdown(&ctx);
  return 0;
}
