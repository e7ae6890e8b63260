// Messaging probes: the per-tick DDS traffic of the graph's nodes in C against rcl, without
// their computation, with CPU burnt in its place, or (composed-core) with the package's own
// computation embedded (built and run by tools/perf/bench_rate_c_probes.py; measurement only,
// not part of the package). Every message is a pre-encoded CDR template (encoded by the package's
// own layouts) whose header stamp is overwritten; QoS as the graph's CONTROL_QOS (reliable,
// keep last 10, volatile).
//
//   probe controller LIMB COMMAND.bin
//       subscribes /limbs/state (waited on) and /limbs/reference (polled, as the Python
//       controller does), answers every state on /limb_<LIMB>/command with the state's stamp.
//   probe trajectory RATE_HZ REFERENCE.bin POSE.bin
//       a timer publishing /limbs/reference and /platform/pose_reference every period.
//   probe bridge RATE_HZ WARMUP_S WINDOW_S STATE.bin POSE.bin
//       a timer publishing /limbs/state and /platform/pose every period; at each tick it takes
//       the commands that arrived and counts the tick on time if all six answer the previous
//       state, as the Python bridge does; after WARMUP_S it measures for WINDOW_S (whole
//       periods of its grid, each a tick or a missed one) and prints the figures as one JSON
//       object on stdout, then exits.
//
// Lockstep (as the graph under use_sim_time; stamps are tick k times 1 ms):
//   probe controller-lockstep LIMB COMMAND.bin
//       answers state k once it also has a reference stamped k or later; /clock is
//       subscribed and drained, never waited on (polled, as the package's nodes do).
//   probe trajectory-lockstep REFERENCE.bin POSE.bin
//       on /clock k publishes the references for k + 1.
//   probe bridge-lockstep WARMUP_S WINDOW_S STATE.bin POSE.bin CLOCK.bin
//       publishes /clock, /limbs/state and /platform/pose for tick k and starts tick k + 1
//       as soon as all six commands for k are in; after WARMUP_S (discovery) it measures for
//       WINDOW_S and prints ticks per wall second as JSON, then exits.
//
// Composed (the whole graph in one process, as smc_stewart.nodes.composed, one thread):
//   probe composed RATE_HZ WARMUP_S WINDOW_S DIR [BRIDGE_US TRAJECTORY_US CONTROLLER_US]
//       the bridge, the trajectory and six controller nodes in one context; between the
//       bridge's ticks the trajectory publishes and the controllers answer what arrived (DIR
//       holds the templates); the bridge's figures as in `bridge`.
//   probe composed-core RATE_HZ WARMUP_S WINDOW_S DIR
//       the same with the package's real computation in place of burnt CPU: core_work.py
//       (embedded Python) steps the simulated limbs and the forward kinematics where the
//       bridge computes, the planner where the trajectory does, each limb's law where its
//       controller does.
//       At the end a second JSON line: core_work.report() (the calls made and the state they
//       left, which a lockstep run makes reproducible in Python).
//   probe composed-lockstep WARMUP_S WINDOW_S DIR [BRIDGE_US TRAJECTORY_US CONTROLLER_US]
//   probe composed-core-lockstep WARMUP_S WINDOW_S DIR
//       the same stepped in lockstep (as bridge-lockstep): after the bridge has published
//       tick k the trajectory answers its /clock and each controller its state, in turn.
//
// A trailing WORK_US (default 0) makes a role burn that much CPU per tick (per state for a
// controller) before it publishes: the computation of a compiled node, emulated.
// Each role prints its CPU per tick (or per state) on stderr when it ends.
#ifdef WITH_PYTHON
#include <Python.h>  // composed-core: the package's numpy core, embedded
#endif
#include <rcl/rcl.h>
#include <rcl/error_handling.h>
#include <rmw/rmw.h>
#include <rosidl_runtime_c/message_type_support_struct.h>
#include <sensor_msgs/msg/joint_state.h>
#include <geometry_msgs/msg/pose_stamped.h>
#include <rosgraph_msgs/msg/clock.h>
#include <errno.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define N_LIMBS 6
#define RING 256

static volatile sig_atomic_t stop = 0;
static void on_signal(int s) { (void)s; stop = 1; }

#define CHECK(x) do { rcl_ret_t r_ = (x); if (r_ != RCL_RET_OK) { \
  fprintf(stderr, "%s failed: %s\n", #x, rcl_get_error_string().str); exit(1); } } while (0)

static rcl_context_t ctx;
static rcl_node_t nodes[8], *node = NULL;  // node: the newest, which start() made
static rcl_allocator_t alloc;
static rmw_qos_profile_t qos;

static const rosidl_message_type_support_t *joint_state_ts(void) {
  return ROSIDL_GET_MSG_TYPE_SUPPORT(sensor_msgs, msg, JointState);
}
static const rosidl_message_type_support_t *pose_ts(void) {
  return ROSIDL_GET_MSG_TYPE_SUPPORT(geometry_msgs, msg, PoseStamped);
}

static const rosidl_message_type_support_t *clock_ts(void) {
  return ROSIDL_GET_MSG_TYPE_SUPPORT(rosgraph_msgs, msg, Clock);
}

#define TICK_NS 1000000LL  // lockstep stamps: tick k is k ms of simulated time

static int64_t now_ns(clockid_t clock) {
  struct timespec t;
  clock_gettime(clock, &t);
  return (int64_t)t.tv_sec * 1000000000LL + t.tv_nsec;
}

// A node in this process's context (made at the first call); the entities made next are its.
static void start(const char *name) {
  static int initialised = 0;
  if (!initialised) {
    alloc = rcl_get_default_allocator();
    rcl_init_options_t io = rcl_get_zero_initialized_init_options();
    CHECK(rcl_init_options_init(&io, alloc));
    ctx = rcl_get_zero_initialized_context();
    CHECK(rcl_init(0, NULL, &io, &ctx));
    initialised = 1;
  }
  static int n_nodes = 0;
  node = &nodes[n_nodes++];
  *node = rcl_get_zero_initialized_node();
  rcl_node_options_t no = rcl_node_get_default_options();
  CHECK(rcl_node_init(node, name, "", &ctx, &no));
  qos = rmw_qos_profile_default;  // reliable, keep last, volatile
  qos.depth = 10;
  signal(SIGINT, on_signal);
  signal(SIGTERM, on_signal);
}

static rcl_subscription_t subscribe(const rosidl_message_type_support_t *ts, const char *topic) {
  rcl_subscription_t sub = rcl_get_zero_initialized_subscription();
  rcl_subscription_options_t so = rcl_subscription_get_default_options();
  so.qos = qos;
  CHECK(rcl_subscription_init(&sub, node, ts, topic, &so));
  return sub;
}

static rcl_publisher_t advertise(const rosidl_message_type_support_t *ts, const char *topic) {
  rcl_publisher_t pub = rcl_get_zero_initialized_publisher();
  rcl_publisher_options_t po = rcl_publisher_get_default_options();
  po.qos = qos;
  CHECK(rcl_publisher_init(&pub, node, ts, topic, &po));
  return pub;
}

// A limb controller's entities on the newest node: the state and the references in, its
// command out.
typedef struct {
  rcl_subscription_t state, ref;
  rcl_publisher_t command;
} controller_io_t;

static controller_io_t controller_io(int limb) {
  char topic[32];
  snprintf(topic, sizeof topic, "/limb_%d/command", limb);
  controller_io_t io = {subscribe(joint_state_ts(), "/limbs/state"),
                        subscribe(joint_state_ts(), "/limbs/reference"),
                        advertise(joint_state_ts(), topic)};
  return io;
}

// The bridge's six command subscriptions, limb i + 1 at cmd[i].
static void subscribe_commands(rcl_subscription_t cmd[N_LIMBS]) {
  for (int i = 0; i < N_LIMBS; i++) {
    char topic[32];
    snprintf(topic, sizeof topic, "/limb_%d/command", i + 1);
    cmd[i] = subscribe(joint_state_ts(), topic);
  }
}

// A serialized message holding the template file's bytes.
static rcl_serialized_message_t load(const char *path) {
  rcl_serialized_message_t msg = rmw_get_zero_initialized_serialized_message();
  if (rmw_serialized_message_init(&msg, 4096, &alloc)) exit(1);
  FILE *f = fopen(path, "rb");
  if (!f) { perror(path); exit(2); }
  msg.buffer_length = fread(msg.buffer, 1, msg.buffer_capacity, f);
  fclose(f);
  return msg;
}

static rcl_serialized_message_t buffer(void) {
  rcl_serialized_message_t msg = rmw_get_zero_initialized_serialized_message();
  if (rmw_serialized_message_init(&msg, 4096, &alloc)) exit(1);
  return msg;
}

// A wait set with room for ``n`` subscriptions.
static rcl_wait_set_t wait_set(size_t n) {
  rcl_wait_set_t ws = rcl_get_zero_initialized_wait_set();
  CHECK(rcl_wait_set_init(&ws, n, 0, 0, 0, 0, 0, &ctx, alloc));
  return ws;
}

// Wait up to ``timeout_ns`` for any of the ``n`` subscriptions (NULL entries left out).
static rcl_ret_t wait_on(rcl_wait_set_t *ws, rcl_subscription_t *const *subs, int n,
                         int64_t timeout_ns) {
  CHECK(rcl_wait_set_clear(ws));
  for (int i = 0; i < n; i++)
    if (subs[i]) CHECK(rcl_wait_set_add_subscription(ws, subs[i], NULL));
  return rcl_wait(ws, timeout_ns);
}

// Take and drop everything queued on ``sub`` (a polled subscription's backlog).
static void drain(rcl_subscription_t *sub, rcl_serialized_message_t *scratch) {
  rmw_message_info_t info;
  while (rcl_take_serialized_message(sub, scratch, &info, NULL) == RCL_RET_OK) {}
}

// header.stamp (int32 sec, uint32 nanosec) right after the 4-byte CDR encapsulation header.
static void put_stamp(rcl_serialized_message_t *msg, int64_t ns) {
  int32_t sec = (int32_t)(ns / 1000000000LL);
  uint32_t nsec = (uint32_t)(ns % 1000000000LL);
  memcpy(msg->buffer + 4, &sec, 4);
  memcpy(msg->buffer + 8, &nsec, 4);
}
static int64_t get_stamp(const rcl_serialized_message_t *msg) {
  int32_t sec;
  uint32_t nsec;
  memcpy(&sec, msg->buffer + 4, 4);
  memcpy(&nsec, msg->buffer + 8, 4);
  return (int64_t)sec * 1000000000LL + nsec;
}

static void report_cpu(const char *who, long n, const char *per) {
  double cpu = now_ns(CLOCK_PROCESS_CPUTIME_ID) * 1e-9;
  fprintf(stderr, "%s: %ld %ss, %.3f s CPU, %.1f us per %s\n", who, n, per, cpu,
          n ? 1e6 * cpu / n : 0.0, per);
}

// Sleep until the next grid point of the period after *next_ns; ticks skipped when late.
static long sleep_until(int64_t *next_ns, int64_t period_ns) {
  struct timespec t = {(time_t)(*next_ns / 1000000000LL), (long)(*next_ns % 1000000000LL)};
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &t, NULL) == EINTR && !stop) {}
  int64_t now = now_ns(CLOCK_MONOTONIC);
  *next_ns += period_ns;
  long skipped = 0;
  if (*next_ns <= now) {  // behind: as an rcl timer, the next call on the grid, not a burst
    skipped = (long)((now - *next_ns) / period_ns) + 1;
    *next_ns += skipped * period_ns;
  }
  return skipped;
}

// CPU each role burns per tick (a stand-in for a node's computation), and the burning.
enum { BRIDGE, TRAJECTORY, CONTROLLER };
static double work_us[3] = {0.0, 0.0, 0.0};
#ifdef WITH_PYTHON
// composed-core: core_work.py's bridge_tick(), trajectory_tick(), controller_tick(i) instead.
static PyObject *py_tick[3] = {NULL, NULL, NULL}, *py_limb[N_LIMBS];
static PyObject *py_report = NULL;  // core_work.report(): what the core computed, as JSON
#endif
static void work_of(int role, int limb) {
#ifdef WITH_PYTHON
  if (py_tick[role]) {
    PyObject *r = PyObject_CallObject(py_tick[role], role == CONTROLLER ? py_limb[limb] : NULL);
    if (!r) { PyErr_Print(); exit(1); }
    Py_DECREF(r);
    return;
  }
#else
  (void)limb;
#endif
  if (work_us[role] <= 0.0) return;
  int64_t until = now_ns(CLOCK_THREAD_CPUTIME_ID) + (int64_t)(work_us[role] * 1e3);
  while (now_ns(CLOCK_THREAD_CPUTIME_ID) < until) {}
}
static void work(int role) { work_of(role, 0); }

// A controller's answer to the state of ``stamp``: its computation, then the command
// (``limb``: 0-based, which law the composed core steps).
static void answer_state(controller_io_t *io, rcl_serialized_message_t *out, int limb,
                         int64_t stamp) {
  work_of(CONTROLLER, limb);
  put_stamp(out, stamp);
  CHECK(rcl_publish_serialized_message(&io->command, out, NULL));
}

// The trajectory's publications (the limb references and the pose reference), their
// templates, and one tick of it: its computation, then both stamped ``stamp``.
typedef struct {
  rcl_publisher_t ref_pub, pose_pub;
  rcl_serialized_message_t ref, pose;
} trajectory_io_t;

static trajectory_io_t trajectory_io(const char *reference_path, const char *pose_path) {
  trajectory_io_t t = {advertise(joint_state_ts(), "/limbs/reference"),
                       advertise(pose_ts(), "/platform/pose_reference"), load(reference_path),
                       load(pose_path)};
  return t;
}

static void publish_references(trajectory_io_t *t, int64_t stamp) {
  work(TRAJECTORY);
  put_stamp(&t->pose, stamp);
  put_stamp(&t->ref, stamp);
  CHECK(rcl_publish_serialized_message(&t->pose_pub, &t->pose, NULL));
  CHECK(rcl_publish_serialized_message(&t->ref_pub, &t->ref, NULL));
}

static int controller(int limb, const char *command_path) {
  char name[32];
  snprintf(name, sizeof name, "probe_controller_%d", limb);
  start(name);
  controller_io_t io = controller_io(limb);
  rcl_serialized_message_t out = load(command_path), in = buffer(), junk = buffer();
  rcl_wait_set_t ws = wait_set(1);
  rcl_subscription_t *waited[] = {&io.state};
  long states = 0;
  while (!stop) {
    rcl_ret_t w = wait_on(&ws, waited, 1, RCL_MS_TO_NS(100));
    if (w == RCL_RET_TIMEOUT) continue;
    if (w != RCL_RET_OK) break;
    rmw_message_info_t info;
    while (rcl_take_serialized_message(&io.state, &in, &info, NULL) == RCL_RET_OK) {
      drain(&io.ref, &junk);
      answer_state(&io, &out, limb - 1, get_stamp(&in));
      states++;
    }
  }
  snprintf(name, sizeof name, "probe controller %d", limb);
  report_cpu(name, states, "state");
  return 0;
}

static int trajectory(double rate_hz, const char *reference_path, const char *pose_path) {
  start("probe_trajectory");
  trajectory_io_t t = trajectory_io(reference_path, pose_path);
  int64_t period = (int64_t)(1e9 / rate_hz), next = now_ns(CLOCK_MONOTONIC) + period;
  long ticks = 0;
  while (!stop) {
    sleep_until(&next, period);
    publish_references(&t, now_ns(CLOCK_REALTIME));
    ticks++;
  }
  report_cpu("probe trajectory", ticks, "tick");
  return 0;
}

static int cmp_double(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}
static double percentile(double *v, long n, double q) {
  if (n == 0) return -1.0;
  qsort(v, n, sizeof *v, cmp_double);
  double pos = q / 100.0 * (n - 1);
  long i = (long)pos;
  return i + 1 < n ? v[i] + (pos - i) * (v[i + 1] - v[i]) : v[i];
}

// ``serve`` (composed): runs the process's other nodes until the next tick's deadline, in
// place of the bridge's sleep; NULL: the bridge sleeps.
static int bridge(double rate_hz, double warmup_s, double window_s, const char *state_path,
                  const char *pose_path, void (*serve)(int64_t deadline_ns)) {
  start("probe_bridge");
  rcl_subscription_t cmd[N_LIMBS];
  subscribe_commands(cmd);
  rcl_publisher_t state_pub = advertise(joint_state_ts(), "/limbs/state");
  rcl_publisher_t pose_pub = advertise(pose_ts(), "/platform/pose");
  rcl_serialized_message_t state = load(state_path), pose = load(pose_path), in = buffer();
  int64_t period = (int64_t)(1e9 / rate_hz);
  long n_max = (long)(window_s * rate_hz) + 16;
  double *periods_us = calloc(n_max, sizeof(double));
  double *latency_us = calloc(n_max * N_LIMBS, sizeof(double));
  int64_t stamp_of[RING] = {0}, sent_of[RING] = {0};
  long cmd_tick[N_LIMBS];
  for (int i = 0; i < N_LIMBS; i++) cmd_tick[i] = -1;
  long tick = -1, on_time = 0, late = 0, missed = 0, n_periods = 0, n_latency = 0, window_ticks = 0;
  long matched = 0, unmatched = 0;  // the window's commands answering a kept tick, or none
  // The window is whole periods of the timer's grid t0 + j * period: grid points j_begin (the
  // first at or after the warm-up) to j_end - 1. Each is a tick or a missed (skipped) one, so
  // ticks + missed_ticks == expected_ticks however late the ticks ran.
  int64_t t0 = now_ns(CLOCK_MONOTONIC), next = t0 + period, last_wake = 0;
  long j_begin = (long)ceil(warmup_s * 1e9 / period), expected = (long)(window_s * rate_hz);
  long j_end = j_begin + expected;
  double cpu_begin = 0.0;
  int measuring = 0;
  while (!stop) {
    if (serve) serve(next);
    long j = (long)((next - t0) / period);  // the grid point this wake is for
    long skipped = sleep_until(&next, period);  // grid points j + 1 .. j + skipped
    int64_t wake = now_ns(CLOCK_MONOTONIC);
    if (j >= j_end) break;
    if (!measuring && j >= j_begin) {
      measuring = 1;
      cpu_begin = now_ns(CLOCK_PROCESS_CPUTIME_ID) * 1e-9;
    }
    long first = j + 1 > j_begin ? j + 1 : j_begin;
    long last = j + skipped < j_end ? j + skipped : j_end - 1;
    if (last >= first) missed += last - first + 1;  // the skipped grid points in the window
    rmw_message_info_t info;
    for (int i = 0; i < N_LIMBS; i++) {
      while (rcl_take_serialized_message(&cmd[i], &in, &info, NULL) == RCL_RET_OK) {
        int64_t stamp = get_stamp(&in);
        long k = tick;
        for (; k > tick - RING && k >= 0; k--) {  // the tick it answers
          if (stamp_of[k % RING] == stamp) {
            if (k > cmd_tick[i]) cmd_tick[i] = k;
            if (measuring && k == tick && info.received_timestamp > 0)
              latency_us[n_latency++ % (n_max * N_LIMBS)] =
                (info.received_timestamp - sent_of[k % RING]) * 1e-3;
            break;
          }
        }
        if (measuring) {
          if (k > tick - RING && k >= 0) matched++; else unmatched++;
        }
      }
    }
    if (measuring) {
      window_ticks++;
      if (last_wake) periods_us[n_periods++ % n_max] = fabs((wake - last_wake) * 1e-3 - period * 1e-3);
      if (tick >= 0) {
        int all = 1;
        for (int i = 0; i < N_LIMBS; i++) all &= cmd_tick[i] >= tick;
        if (all) on_time++; else late++;
      }
    }
    last_wake = wake;
    work(BRIDGE);
    tick++;
    int64_t stamp = now_ns(CLOCK_REALTIME);
    stamp_of[tick % RING] = stamp;
    sent_of[tick % RING] = stamp;
    put_stamp(&state, stamp);
    put_stamp(&pose, stamp);
    CHECK(rcl_publish_serialized_message(&state_pub, &state, NULL));
    CHECK(rcl_publish_serialized_message(&pose_pub, &pose, NULL));
  }
  double cpu = now_ns(CLOCK_PROCESS_CPUTIME_ID) * 1e-9 - cpu_begin;
  long np = n_periods < n_max ? n_periods : n_max;
  long nl = n_latency < n_max * N_LIMBS ? n_latency : n_max * N_LIMBS;
  double jitter_p99 = percentile(periods_us, np, 99);
  double lat50 = percentile(latency_us, nl, 50), lat99 = percentile(latency_us, nl, 99);
  printf("{\"rate_hz\": %.1f, \"window_s\": %.2f, \"ticks\": %ld, \"expected_ticks\": %ld, "
         "\"on_time_ticks\": %ld, \"late_ticks\": %ld, \"commands_matched\": %ld, "
         "\"commands_unmatched\": %ld, "
         "\"on_time_ratio\": %.4f, \"missed_ticks\": %ld, \"period_jitter_p99_us\": %.1f, "
         "\"command_latency_p50_us\": %.1f, \"command_latency_p99_us\": %.1f, "
         "\"bridge_cpu_share\": %.3f}\n",
         rate_hz, window_s, window_ticks, expected, on_time, late, matched, unmatched,
         (on_time + late) ? (double)on_time / (on_time + late) : 0.0, missed, jitter_p99,
         lat50, lat99, cpu / window_s);
  fflush(stdout);
  report_cpu("probe bridge", tick + 1, "tick");
  return 0;
}

static int controller_lockstep(int limb, const char *command_path) {
  char name[48];
  snprintf(name, sizeof name, "probe_controller_lockstep_%d", limb);
  start(name);
  controller_io_t io = controller_io(limb);
  rcl_subscription_t clock = subscribe(clock_ts(), "/clock");
  rcl_serialized_message_t out = load(command_path), in = buffer();
  rcl_wait_set_t ws = wait_set(2);
  int64_t pending = -1, latest_ref = -1;  // the state waiting for its reference; newest ref
  long states = 0;
  while (!stop) {
    rcl_subscription_t *waited[] = {&io.state, pending >= 0 ? &io.ref : NULL};
    rcl_ret_t w = wait_on(&ws, waited, 2, RCL_MS_TO_NS(100));
    if (w == RCL_RET_TIMEOUT) continue;
    if (w != RCL_RET_OK) break;
    rmw_message_info_t info;
    drain(&clock, &in);
    while (rcl_take_serialized_message(&io.ref, &in, &info, NULL) == RCL_RET_OK) {
      int64_t stamp = get_stamp(&in);
      if (stamp > latest_ref) latest_ref = stamp;
    }
    while (rcl_take_serialized_message(&io.state, &in, &info, NULL) == RCL_RET_OK)
      pending = get_stamp(&in);
    if (pending >= 0 && latest_ref >= pending) {
      answer_state(&io, &out, limb - 1, pending);
      pending = -1;
      states++;
    }
  }
  snprintf(name, sizeof name, "probe controller-lockstep %d", limb);
  report_cpu(name, states, "state");
  return 0;
}

static int trajectory_lockstep(const char *reference_path, const char *pose_path) {
  start("probe_trajectory_lockstep");
  rcl_subscription_t clock = subscribe(clock_ts(), "/clock");
  trajectory_io_t t = trajectory_io(reference_path, pose_path);
  rcl_serialized_message_t in = buffer();
  rcl_wait_set_t ws = wait_set(1);
  rcl_subscription_t *waited[] = {&clock};
  long ticks = 0;
  while (!stop) {
    rcl_ret_t w = wait_on(&ws, waited, 1, RCL_MS_TO_NS(100));
    if (w == RCL_RET_TIMEOUT) continue;
    if (w != RCL_RET_OK) break;
    rmw_message_info_t info;
    while (rcl_take_serialized_message(&clock, &in, &info, NULL) == RCL_RET_OK) {
      publish_references(&t, get_stamp(&in) + TICK_NS);
      ticks++;
    }
  }
  report_cpu("probe trajectory-lockstep", ticks, "tick");
  return 0;
}

// ``serve`` (composed): runs the process's other nodes on tick k's messages (stamp given)
// before the bridge waits for the commands; NULL: they run in processes of their own.
static int bridge_lockstep(double warmup_s, double window_s, const char *state_path,
                           const char *pose_path, const char *clock_path,
                           void (*serve)(int64_t stamp)) {
  start("probe_bridge_lockstep");
  rcl_subscription_t cmd[N_LIMBS];
  subscribe_commands(cmd);
  rcl_publisher_t clock_pub = advertise(clock_ts(), "/clock");
  rcl_publisher_t state_pub = advertise(joint_state_ts(), "/limbs/state");
  rcl_publisher_t pose_pub = advertise(pose_ts(), "/platform/pose");
  rcl_serialized_message_t state = load(state_path), pose = load(pose_path);
  rcl_serialized_message_t clock = load(clock_path), in = buffer();
  rcl_wait_set_t ws = wait_set(N_LIMBS);
  struct timespec pause = {(time_t)warmup_s, (long)((warmup_s - (long)warmup_s) * 1e9)};
  nanosleep(&pause, NULL);  // discovery
  int64_t t0 = now_ns(CLOCK_MONOTONIC), end = t0 + (int64_t)(window_s * 1e9), now = t0;
  double cpu0 = now_ns(CLOCK_PROCESS_CPUTIME_ID) * 1e-9;
  long tick = 0, stalls = 0;
  while (!stop && now < end) {
    work(BRIDGE);
    int64_t stamp = tick * TICK_NS;
    put_stamp(&clock, stamp);
    put_stamp(&state, stamp);
    put_stamp(&pose, stamp);
    CHECK(rcl_publish_serialized_message(&clock_pub, &clock, NULL));
    CHECK(rcl_publish_serialized_message(&state_pub, &state, NULL));
    CHECK(rcl_publish_serialized_message(&pose_pub, &pose, NULL));
    if (serve) serve(stamp);
    int answered = 0, have[N_LIMBS] = {0};
    while (answered < N_LIMBS && !stop) {
      rcl_subscription_t *waited[N_LIMBS];
      for (int i = 0; i < N_LIMBS; i++) waited[i] = have[i] ? NULL : &cmd[i];
      rcl_ret_t w = wait_on(&ws, waited, N_LIMBS, RCL_MS_TO_NS(1000));
      if (w == RCL_RET_TIMEOUT) { stalls++; break; }  // a lost start: tick again
      if (w != RCL_RET_OK) return 1;
      rmw_message_info_t info;
      for (int i = 0; i < N_LIMBS; i++)
        while (rcl_take_serialized_message(&cmd[i], &in, &info, NULL) == RCL_RET_OK)
          if (get_stamp(&in) == stamp && !have[i]) { have[i] = 1; answered++; }
    }
    if (answered == N_LIMBS) tick++;
    now = now_ns(CLOCK_MONOTONIC);
  }
  double wall = (now - t0) * 1e-9, cpu = now_ns(CLOCK_PROCESS_CPUTIME_ID) * 1e-9 - cpu0;
  printf("{\"lockstep\": true, \"window_s\": %.2f, \"ticks\": %ld, "
         "\"simulated_s_per_wall_s_at_1khz\": %.3f, \"tick_us_mean\": %.1f, \"stalls\": %ld, "
         "\"bridge_cpu_share\": %.3f}\n",
         wall, tick, tick * 1e-3 / wall, tick ? wall * 1e6 / tick : 0.0, stalls, cpu / wall);
  fflush(stdout);
  report_cpu("probe bridge-lockstep", tick, "tick");
  return 0;
}

// ---- composed: the trajectory and six controllers served between the bridge's ticks ----------

static controller_io_t c_io[N_LIMBS];
static rcl_subscription_t *c_waited[N_LIMBS];  // the six state subscriptions
static trajectory_io_t t_io;
static rcl_serialized_message_t c_out[N_LIMBS], c_in;
static rcl_wait_set_t c_ws;
static long c_states = 0;

static void serve_composed(int64_t deadline_ns) {
  publish_references(&t_io, now_ns(CLOCK_REALTIME));  // its timer, due with the bridge's
  for (;;) {  // the controllers, as a single-threaded executor, until the deadline
    int64_t left = deadline_ns - now_ns(CLOCK_MONOTONIC);
    if (left <= 0 || stop) return;
    if (wait_on(&c_ws, c_waited, N_LIMBS, left) != RCL_RET_OK) return;  // timeout: deadline
    rmw_message_info_t info;
    for (int i = 0; i < N_LIMBS; i++) {
      while (rcl_take_serialized_message(&c_io[i].state, &c_in, &info, NULL) == RCL_RET_OK) {
        int64_t state_stamp = get_stamp(&c_in);
        drain(&c_io[i].ref, &c_in);
        answer_state(&c_io[i], &c_out[i], i, state_stamp);
        c_states++;
      }
    }
  }
}

static rcl_subscription_t t_clock, c_clock[N_LIMBS];
static rcl_wait_set_t one_ws;

// The newest stamp on ``sub`` once one at or after ``min_stamp`` has arrived (lockstep).
static int64_t await_stamp(rcl_subscription_t *sub, int64_t min_stamp) {
  int64_t newest = -1;
  rmw_message_info_t info;
  for (;;) {
    while (rcl_take_serialized_message(sub, &c_in, &info, NULL) == RCL_RET_OK)
      if (get_stamp(&c_in) > newest) newest = get_stamp(&c_in);
    if (newest >= min_stamp || stop) return newest;
    rcl_ret_t w = wait_on(&one_ws, &sub, 1, RCL_MS_TO_NS(1000));
    if (w != RCL_RET_OK && w != RCL_RET_TIMEOUT) exit(1);
  }
}

static void serve_composed_lockstep(int64_t stamp) {
  await_stamp(&t_clock, stamp);  // the trajectory: /clock k, the references for k + 1
  publish_references(&t_io, stamp + TICK_NS);
  for (int i = 0; i < N_LIMBS; i++) {  // each controller: state k and a reference >= k
    await_stamp(&c_io[i].state, stamp);
    await_stamp(&c_io[i].ref, stamp);
    drain(&c_clock[i], &c_in);
    answer_state(&c_io[i], &c_out[i], i, stamp);
    c_states++;
  }
}

static int composed(double rate_hz, double warmup_s, double window_s, const char *dir,
                    int lockstep) {
  char path[512], name[48], state_path[512], pose_path[512], clock_path[512];
  snprintf(path, sizeof path, "%s/reference.bin", dir);
  snprintf(state_path, sizeof state_path, "%s/state.bin", dir);
  snprintf(pose_path, sizeof pose_path, "%s/pose.bin", dir);
  snprintf(clock_path, sizeof clock_path, "%s/clock.bin", dir);
  start("probe_trajectory");
  if (lockstep) t_clock = subscribe(clock_ts(), "/clock");
  t_io = trajectory_io(path, pose_path);
  for (int i = 0; i < N_LIMBS; i++) {
    snprintf(name, sizeof name, "probe_controller_%d", i + 1);
    start(name);
    c_io[i] = controller_io(i + 1);
    c_waited[i] = &c_io[i].state;
    if (lockstep) c_clock[i] = subscribe(clock_ts(), "/clock");  // polled, never waited on
    snprintf(path, sizeof path, "%s/command_%d.bin", dir, i + 1);
    c_out[i] = load(path);
  }
  c_in = buffer();
  c_ws = wait_set(N_LIMBS);
  one_ws = wait_set(1);
  int rc = lockstep ? bridge_lockstep(warmup_s, window_s, state_path, pose_path, clock_path,
                                      serve_composed_lockstep)
                    : bridge(rate_hz, warmup_s, window_s, state_path, pose_path, serve_composed);
  report_cpu("probe composed (controller states)", c_states, "state");
#ifdef WITH_PYTHON
  if (py_report) {  // composed-core: a second JSON line, after the bridge's figures
    PyObject *r = PyObject_CallObject(py_report, NULL);
    const char *text = r ? PyUnicode_AsUTF8(r) : NULL;
    if (!text) { PyErr_Print(); exit(1); }
    printf("%s\n", text);
    fflush(stdout);
    Py_DECREF(r);
  }
#endif
  return rc;
}

// The package's core in this process (PYTHONPATH must reach smc_stewart and core_work.py).
#ifdef WITH_PYTHON
static void embed_core(double rate_hz) {
  Py_InitializeEx(0);  // no Python signal handlers: SIGINT/SIGTERM stay ours
  PyObject *mod = PyImport_ImportModule("core_work");
  if (!mod) { PyErr_Print(); exit(1); }
  PyObject *r = PyObject_CallMethod(mod, "setup", "d", rate_hz);
  if (!r) { PyErr_Print(); exit(1); }
  Py_DECREF(r);
  const char *names[3] = {"bridge_tick", "trajectory_tick", "controller_tick"};
  for (int i = 0; i < 3; i++)
    if (!(py_tick[i] = PyObject_GetAttrString(mod, names[i]))) { PyErr_Print(); exit(1); }
  for (int i = 0; i < N_LIMBS; i++) py_limb[i] = Py_BuildValue("(i)", i);
  if (!(py_report = PyObject_GetAttrString(mod, "report"))) { PyErr_Print(); exit(1); }
}
#else
static void embed_core(double rate_hz) {
  (void)rate_hz;
  fputs("composed-core: built without Python.h (no embedded interpreter)\n", stderr);
  exit(2);
}
#endif

int main(int argc, char **argv) {
  const char *usage =
    "usage: probe controller LIMB COMMAND.bin [WORK_US] |\n"
    "       trajectory RATE_HZ REFERENCE.bin POSE.bin [WORK_US] |\n"
    "       bridge RATE_HZ WARMUP_S WINDOW_S STATE.bin POSE.bin [WORK_US] |\n"
    "       controller-lockstep LIMB COMMAND.bin [WORK_US] |\n"
    "       trajectory-lockstep REFERENCE.bin POSE.bin [WORK_US] |\n"
    "       bridge-lockstep WARMUP_S WINDOW_S STATE.bin POSE.bin CLOCK.bin [WORK_US] |\n"
    "       composed RATE_HZ WARMUP_S WINDOW_S DIR [BRIDGE_US TRAJECTORY_US CONTROLLER_US] |\n"
    "       composed-core RATE_HZ WARMUP_S WINDOW_S DIR |\n"
    "       composed-lockstep WARMUP_S WINDOW_S DIR [BRIDGE_US TRAJECTORY_US CONTROLLER_US] |\n"
    "       composed-core-lockstep WARMUP_S WINDOW_S DIR\n";
  const char *role = argc > 1 ? argv[1] : "";
  if (!strcmp(role, "composed-core") && argc == 6) {
    embed_core(atof(argv[2]));
    return composed(atof(argv[2]), atof(argv[3]), atof(argv[4]), argv[5], 0);
  }
  if (!strcmp(role, "composed-core-lockstep") && argc == 5) {
    embed_core(1e9 / TICK_NS);
    return composed(0.0, atof(argv[2]), atof(argv[3]), argv[4], 1);
  }
  if (!strcmp(role, "composed")) {
    if (argc != 6 && argc != 9) { fputs(usage, stderr); return 2; }
    for (int i = 0; argc == 9 && i < 3; i++) work_us[i] = atof(argv[6 + i]);
    return composed(atof(argv[2]), atof(argv[3]), atof(argv[4]), argv[5], 0);
  }
  if (!strcmp(role, "composed-lockstep")) {
    if (argc != 5 && argc != 8) { fputs(usage, stderr); return 2; }
    for (int i = 0; argc == 8 && i < 3; i++) work_us[i] = atof(argv[5 + i]);
    return composed(0.0, atof(argv[2]), atof(argv[3]), argv[4], 1);
  }
  int n = !strcmp(role, "controller") || !strcmp(role, "controller-lockstep") ? 4
        : !strcmp(role, "trajectory") ? 5 : !strcmp(role, "trajectory-lockstep") ? 4 : 7;
  int slot = !strncmp(role, "controller", 10) ? CONTROLLER
           : !strncmp(role, "trajectory", 10) ? TRAJECTORY : BRIDGE;
  if (argc == n + 1) work_us[slot] = atof(argv[n]);
  else if (argc != n) { fputs(usage, stderr); return 2; }
  if (!strcmp(role, "controller")) return controller(atoi(argv[2]), argv[3]);
  if (!strcmp(role, "trajectory")) return trajectory(atof(argv[2]), argv[3], argv[4]);
  if (!strcmp(role, "controller-lockstep")) return controller_lockstep(atoi(argv[2]), argv[3]);
  if (!strcmp(role, "trajectory-lockstep")) return trajectory_lockstep(argv[2], argv[3]);
  if (!strcmp(role, "bridge-lockstep"))
    return bridge_lockstep(atof(argv[2]), atof(argv[3]), argv[4], argv[5], argv[6], NULL);
  if (!strcmp(role, "bridge"))
    return bridge(atof(argv[2]), atof(argv[3]), atof(argv[4]), argv[5], argv[6], NULL);
  fputs(usage, stderr);
  return 2;
}
