// trocard: the real-time tracking daemon (see daemon/daemon.h and docs/daemon.md).
//   trocard [--config FILE] [--seconds S] [--trajectory FILE]   run
//   trocard --check-config FILE                                  validate, start nothing
// Exit codes: 0 clean stop, 1 runtime failure, 2 usage, 78 configuration error (EX_CONFIG).
#include <signal.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/sinks/systemd_sink.h>
#include <spdlog/spdlog.h>
#include <systemd/sd-daemon.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "core/odometry/odometry.h"
#include "core/rt/clock.h"
#include "core/util/error.h"
#include "daemon/config.h"
#include "daemon/daemon.h"
#include "daemon/realtime.h"

namespace {

using namespace trocar;

constexpr int kExitConfig = 78;

const char* kUsage =
    "usage: trocard [--config FILE] [--seconds S] [--trajectory FILE]\n"
    "       trocard --check-config FILE\n"
    "Runs the tracking daemon: sources -> real-time odometry -> shared memory, UDP and\n"
    "OpenIGTLink. Without --config: the built-in defaults (the live simulator).\n"
    "Signals: SIGTERM/SIGINT stop cleanly, SIGHUP reloads the configuration file.\n";

void setupLogging() {
  // Under systemd stderr goes to the journal anyway, but the journal sink keeps priorities.
  if (std::getenv("JOURNAL_STREAM") || std::getenv("INVOCATION_ID")) {
    spdlog::set_default_logger(std::make_shared<spdlog::logger>(
        "trocard", std::make_shared<spdlog::sinks::systemd_sink_mt>("trocard")));
  } else {
    spdlog::set_default_logger(spdlog::stderr_color_mt("trocard"));
  }
}

void printSummary(const Daemon& d) {
  const DaemonStats s = d.stats();
  const DaemonAccuracy a = d.accuracy();
  std::printf("trocard summary\n");
  std::printf("  run            %.1f s, %llu frames delivered, %llu processed (%.1f Hz)\n",
              s.seconds, static_cast<unsigned long long>(s.frames_delivered),
              static_cast<unsigned long long>(s.frames_processed),
              s.seconds > 0 ? s.frames_processed / s.seconds : 0.0);
  std::printf("  drops          frames: ring %llu, no slot %llu; samples %llu; keyframes %llu\n",
              static_cast<unsigned long long>(s.frames_dropped_ring),
              static_cast<unsigned long long>(s.frames_no_slot),
              static_cast<unsigned long long>(s.sensors_dropped),
              static_cast<unsigned long long>(s.keyframes_dropped));
  std::printf(
      "  status         initialising %llu, tracking %llu, degraded %llu, lost %llu\n",
      static_cast<unsigned long long>(s.status[0]), static_cast<unsigned long long>(s.status[1]),
      static_cast<unsigned long long>(s.status[2]), static_cast<unsigned long long>(s.status[3]));
  std::printf(
      "  latency        frame stamp -> pose in shared memory: p50 %.2f, p99 %.2f, max %.2f ms\n",
      s.latency_median_ms, s.latency_p99_ms, s.latency_max_ms);
  std::printf(
      "  odometry step  track(): p50 %.2f, p99 %.2f, max %.2f ms; before it (delivery, "
      "queue, gyro wait): p50 %.2f, p99 %.2f ms\n",
      s.step_median_ms, s.step_p99_ms, s.step_max_ms, s.before_step_median_ms,
      s.before_step_p99_ms);
  std::string why;
  for (int i = 1; i < kDaemonRejections; ++i)
    if (s.rejections[i] > 0)
      why += fmt::format("{}{} {}", why.empty() ? "" : ", ", toString(static_cast<Rejection>(i)),
                         s.rejections[i]);
  if (!why.empty()) std::printf("  not tracking   vision rejected: %s\n", why.c_str());
  std::printf("  published      shm %llu, udp %llu (errors %llu), igtl %llu (queue full %llu)\n",
              static_cast<unsigned long long>(s.shm_published),
              static_cast<unsigned long long>(s.udp_sent),
              static_cast<unsigned long long>(s.udp_errors),
              static_cast<unsigned long long>(s.igtl_published),
              static_cast<unsigned long long>(s.igtl_queue_full));
  std::printf("%s", d.source().summary().c_str());
  std::printf("  keyframes      %llu handed off, %llu received\n",
              static_cast<unsigned long long>(s.keyframes_sent),
              static_cast<unsigned long long>(s.keyframes_received));
  if (a.poses > 0) {
    std::printf(
        "  accuracy       %zu poses vs ground truth%s: ATE %.2f mm, rotation %.3f deg, "
        "tracked %.3f, worst tracking %.2f mm\n",
        a.poses, a.aligned_first_pose ? " (vision only: first pose aligned)" : "", a.ate_rmse_mm,
        a.rot_rmse_deg, static_cast<double>(a.tracked) / static_cast<double>(a.poses),
        a.max_tracking_err_mm);
  }
  std::fflush(stdout);
}

// The main thread's job while trocard runs: signals (SIGTERM/SIGINT stop, SIGHUP reloads),
// READY=1, WATCHDOG=1 while every thread's heartbeat is fresh, STATUS= every 5 s; returns when
// it is time to stop (a signal, run.seconds, or a finite source's end).
void runUntilStopped(Daemon& daemon, const DaemonConfig& config, const std::string& config_path,
                     const sigset_t& set) {
  uint64_t watchdog_usec = 0;
  const bool watchdog = sd_watchdog_enabled(0, &watchdog_usec) > 0;
  const int64_t t0 = monotonicNs();
  int64_t next_status = t0;
  bool ready = false;
  for (;;) {
    timespec timeout{0, 200'000'000};
    siginfo_t info;
    const int sig = sigtimedwait(&set, &info, &timeout);
    if (sig == SIGTERM || sig == SIGINT) {
      spdlog::info("{}: stopping", strsignal(sig));
      break;
    }
    if (sig == SIGHUP) {
      sd_notify(0, "RELOADING=1");
      if (config_path.empty()) {
        spdlog::info("SIGHUP: no configuration file to reload");
      } else {
        try {
          for (const std::string& k : daemon.reload(loadDaemonConfig(config_path)))
            spdlog::warn("SIGHUP: {} changed; it takes effect at the next restart", k);
          spdlog::info("SIGHUP: configuration reloaded");
        } catch (const std::exception& e) {
          spdlog::error("SIGHUP: {}; keeping the running configuration", e.what());
        }
      }
      sd_notify(0, "READY=1");
    }
    const int64_t now = monotonicNs();
    if (!ready && daemon.streaming()) {
      ready = true;
      sd_notify(0, "READY=1");
      const std::string h = daemon.source().health();
      spdlog::info("ready ({}, variant {}){}", daemon.source().describe(),
                   toString(daemon.variant()), h.empty() ? "" : "; " + h);
    }
    // The watchdog is fed only while every thread shows it is alive.
    std::string stale;
    if (watchdog) {
      if (daemon.healthy(static_cast<int64_t>(watchdog_usec) * 500, &stale)) {
        sd_notify(0, "WATCHDOG=1");
      } else {
        spdlog::warn("{} thread stalled: withholding the watchdog", stale);
      }
    }
    if (now >= next_status) {
      const std::string line = daemon.statusLine();
      sd_notifyf(0, "STATUS=%s", line.c_str());
      if (now > t0) spdlog::info("{}", line);
      next_status = now + 5'000'000'000;
    }
    if (config.run.seconds > 0 && now - t0 >= static_cast<int64_t>(config.run.seconds * 1e9)) break;
    if (daemon.finished()) {
      spdlog::info("source finished");
      break;
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::string config_path, check_path, trajectory;
  double seconds = -1;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const auto value = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "trocard: %s needs a value\n%s", a.c_str(), kUsage);
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--config") {
      config_path = value();
    } else if (a == "--check-config") {
      check_path = value();
    } else if (a == "--seconds") {
      char* end = nullptr;
      const std::string v = value();
      seconds = std::strtod(v.c_str(), &end);
      if (!end || *end || seconds < 0) {
        std::fprintf(stderr, "trocard: --seconds: expected a number >= 0, got '%s'\n", v.c_str());
        return 2;
      }
    } else if (a == "--trajectory") {
      trajectory = value();
    } else if (a == "-h" || a == "--help") {
      std::fputs(kUsage, stdout);
      return 0;
    } else {
      std::fprintf(stderr, "trocard: unknown argument '%s'\n%s", a.c_str(), kUsage);
      return 2;
    }
  }
  setupLogging();

  DaemonConfig config;
  try {
    if (!check_path.empty()) {
      loadDaemonConfig(check_path);
      std::printf("%s: configuration is valid\n", check_path.c_str());
      return 0;
    }
    if (!config_path.empty()) config = loadDaemonConfig(config_path);
  } catch (const ConfigError& e) {
    std::fprintf(stderr, "trocard: %s\n", e.what());
    return kExitConfig;
  } catch (const InputError& e) {
    std::fprintf(stderr, "trocard: %s\n", e.what());
    return kExitConfig;
  }
  if (seconds >= 0) config.run.seconds = seconds;
  if (!trajectory.empty()) config.run.trajectory = trajectory;
  spdlog::set_level(spdlog::level::from_str(config.log_level));

  // Signals are taken synchronously by this thread; every other thread inherits the mask.
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);

  std::unique_ptr<Daemon> daemon;
  try {
    daemon = std::make_unique<Daemon>(config);
    // After the simulator's clip and the pools exist, before any thread runs.
    if (config.threads.mlockall) {
      std::string why;
      if (!lockAllMemory(&why)) spdlog::warn("{}; pages may fault on the real-time path", why);
    }
    daemon->start();
  } catch (const InputError& e) {
    spdlog::error("{}", e.what());
    return kExitConfig;
  } catch (const std::exception& e) {
    spdlog::error("cannot start: {}", e.what());
    return 1;
  }

  runUntilStopped(*daemon, config, config_path, set);
  sd_notify(0, "STOPPING=1");
  daemon->stop();
  if (!config.run.trajectory.empty()) {
    try {
      daemon->writeTrajectory(config.run.trajectory);
      spdlog::info("trajectory written to {}", config.run.trajectory);
    } catch (const std::exception& e) {
      spdlog::error("{}", e.what());
    }
  }
  if (config.run.summary) printSummary(*daemon);
  return 0;
}
