// trocar listen: receives the daemon's poses like a client (shared memory, UDP or OpenIGTLink
// TCP) and prints them, throttled, with a summary of rate, gaps, status and latency.
// The receiving and the statistics are core/publish/pose_listener.h; this file only prints.
#include <signal.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/publish/pose_listener.h"
#include "core/util/error.h"
#include "tools/trocar/args.h"
#include "tools/trocar/commands.h"

namespace trocar::cli {

namespace {

volatile std::sig_atomic_t g_stop = 0;
void onSignal(int) { g_stop = 1; }

constexpr const char* kUsage =
    "usage: trocar listen (--shm [NAME] [--owner USER] | --udp [ADDR:]PORT | --igtl HOST:PORT)\n"
    "                     [--seconds S] [--all] [--quiet] [--json] [--latency-csv FILE]\n\n"
    "Receives the poses the daemon publishes, as a client would, and prints them (one line\n"
    "per 0.5 s; --all: every pose), a summary each second and one at the end: rate, count,\n"
    "missed poses, status counts (shared memory only) and latency = receive time - pose time\n"
    "(median, p99, max in ms).\n\n"
    "  --shm [NAME]        the shared-memory ring (default /run/trocar/poses, the service's;\n"
    "                      /trocar-poses: POSIX shm, the demo's); every sequence\n"
    "                      number is read, gaps are counted exactly. A missing segment is\n"
    "                      waited for (with --seconds: error if it does not appear in time);\n"
    "                      a restarted daemon is followed. Poses that fail validation (see\n"
    "                      docs/shared-memory.md) are counted as invalid, never shown; a\n"
    "                      segment truncated under the reader ends it (exit 1).\n"
    "  --owner USER|UID    the user the segment must belong to (default: trocar, the service\n"
    "                      user; on a host without it, your own uid). Another owner's, or one\n"
    "                      others may write, is refused (exit 2): it is not trocard's.\n"
    "  --udp [ADDR:]PORT   OpenIGTLink datagrams on PORT (ADDR: a local address or a multicast\n"
    "                      group to join; default any)\n"
    "  --igtl HOST:PORT    connect to the OpenIGTLink TCP server (e.g. 127.0.0.1:18944)\n"
    "  --seconds S         stop after S seconds (default: until Ctrl-C)\n"
    "  --quiet             only the final summary\n"
    "  --json              the final summary as one JSON object on stdout (the rest: stderr)\n"
    "  --latency-csv FILE  every latency sample: seq,t_ns,t_recv_ns,latency_ms[,...]\n\n"
    "OpenIGTLink carries no sequence number: missed poses are estimated from gaps in the\n"
    "timestamps (which include poses the daemon does not send while initialising or lost).\n"
    "Exit: 0 poses received, 1 none received or the connection was lost, 2 bad input.\n";

const char* statusName(uint32_t s) {
  static const char* names[] = {"initialising", "tracking", "degraded", "lost"};
  return s < 4 ? names[s] : "unknown";
}

/// `--shm` may stand alone: give it its default value so that Args sees a value.
std::vector<char*> withShmDefault(int argc, char** argv, std::string* storage) {
  std::vector<char*> v(argv, argv + argc);
  for (size_t i = 2; i < v.size(); ++i) {
    if (std::strcmp(v[i], "--shm") == 0 && (i + 1 == v.size() || v[i + 1][0] == '-')) {
      *storage = std::string("--shm=") + TROCAR_POSE_SHM_DEFAULT_NAME;
      v[i] = storage->data();
    }
  }
  return v;
}

void printLatency(FILE* f, const LatencyStats::Summary& s) {
  if (s.count == 0)
    std::fprintf(f, "latency -");
  else
    std::fprintf(f, "latency ms median %.2f p99 %.2f max %.2f", s.median, s.p99, s.max);
}

void jsonLatency(FILE* f, const char* key, const LatencyStats::Summary& s) {
  if (s.count == 0)
    std::fprintf(f, "\"%s\": null", key);
  else
    std::fprintf(f, "\"%s\": {\"median\": %.4f, \"p99\": %.4f, \"max\": %.4f}", key, s.median,
                 s.p99, s.max);
}

// What the command line asks for, checked.
struct ListenRequest {
  PoseListenerOptions o;
  const char* source_name = "shm";
  bool timed = false, json = false, quiet = false, all = false;
  double seconds = 0;
  std::string seconds_arg, csv_path;
  bool shm() const { return o.source == PoseListenerOptions::Source::kShm; }
};

ListenRequest parseRequest(const Args& a) {
  if (!a.positional().empty())
    throw InputError("unexpected argument '" + a.positional()[0] + "' (see --help)");
  const int sources = int(a.has("shm")) + int(a.has("udp")) + int(a.has("igtl"));
  if (sources != 1) throw InputError("give exactly one of --shm, --udp, --igtl (see --help)");
  if (a.has("owner") && !a.has("shm")) throw InputError("--owner: only with --shm");
  ListenRequest r;
  r.timed = a.has("seconds");
  r.seconds = a.number("seconds", 0);
  r.seconds_arg = a.get("seconds");
  if (r.timed && !(r.seconds > 0 && std::isfinite(r.seconds)))
    throw InputError("--seconds: must be > 0, got '" + a.get("seconds") + "'");
  if (a.has("shm")) {
    r.o.source = PoseListenerOptions::Source::kShm;
    r.o.address = a.get("shm");
    if (a.has("owner")) r.o.owner = a.get("owner");
  } else if (a.has("udp")) {
    r.o.source = PoseListenerOptions::Source::kUdp;
    r.o.address = a.get("udp");
    r.source_name = "udp";
  } else {
    r.o.source = PoseListenerOptions::Source::kIgtl;
    r.o.address = a.get("igtl");
    r.source_name = "igtl";
  }
  if (r.timed) r.o.reserve_samples = size_t(std::min(r.seconds, 86400.0) * 250) + 64;
  r.json = a.has("json");
  r.quiet = a.has("quiet");
  r.all = a.has("all");
  if (a.has("latency-csv")) r.csv_path = a.get("latency-csv");
  return r;
}

// The lines a person reads: poses (throttled), the summary each second and the totals; with
// --json, stdout holds only the JSON object and the rest goes to stderr.
class ListenPrinter {
 public:
  ListenPrinter(const ListenRequest& r, const PoseListener& listener)
      : r_(r), listener_(listener), out_(r.json ? stderr : stdout) {
    if (r.csv_path.empty()) return;
    csv_.open(r.csv_path);
    if (!csv_)
      throw InputError("--latency-csv " + r.csv_path + ": cannot write: " + std::strerror(errno));
    csv_ << (r.shm() ? "seq,t_ns,t_recv_ns,latency_ms,publish_latency_ms,status\n"
                     : "seq,t_ns,t_recv_ns,latency_ms\n");
  }
  FILE* out() const { return out_; }
  void pose(const ReceivedPose& p);
  void summary(const char* label, double rate, size_t first) const;
  void totals() const;
  void json(int64_t t0) const;

 private:
  const ListenRequest& r_;
  const PoseListener& listener_;
  FILE* out_;
  std::ofstream csv_;
  int64_t last_line_ = 0;
};

void ListenPrinter::pose(const ReceivedPose& p) {
  if (csv_.is_open() && p.t_ns != 0) {
    csv_ << p.seq << ',' << p.t_ns << ',' << p.t_recv_ns << ',' << p.latencyMs();
    if (p.has_status) csv_ << ',' << double(p.t_pub_ns - p.t_ns) * 1e-6 << ',' << p.status;
    csv_ << '\n';
  }
  if (r_.quiet || (!r_.all && p.t_recv_ns - last_line_ < 500'000'000)) return;
  last_line_ = p.t_recv_ns;
  const Eigen::Vector3d t = p.T_w_c.translation() * 1e3;
  const Eigen::Quaterniond& q = p.T_w_c.so3().quaternion();
  std::fprintf(
      out_, "%s %-6llu latency %7.2f ms  t_w_c [%8.2f %8.2f %8.2f] mm  q_w_c [%.4f %.4f %.4f %.4f]",
      p.has_status ? "seq" : "#", static_cast<unsigned long long>(p.seq),
      p.t_ns ? p.latencyMs() : 0.0, t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w());
  if (p.has_status)
    std::fprintf(out_, "  %s q %.2f", statusName(p.status), p.quality);
  else
    std::fprintf(out_, "  %s", p.device.c_str());
  std::fputc('\n', out_);
}

void ListenPrinter::summary(const char* label, double rate, size_t first) const {
  const PoseListenerStats& s = listener_.stats();
  std::fprintf(out_, "%s %.1f Hz  count %llu  missed %llu  ", label, rate,
               static_cast<unsigned long long>(s.received),
               static_cast<unsigned long long>(s.missed));
  printLatency(out_, s.latency_ms.summarize(first));
  if (r_.shm()) {
    for (uint32_t k = 0; k < 4; ++k)
      if (s.status[k])
        std::fprintf(out_, "  %s %llu", statusName(k),
                     static_cast<unsigned long long>(s.status[k]));
  }
  std::fputc('\n', out_);
}

void ListenPrinter::totals() const {
  const PoseListenerStats& s = listener_.stats();
  const bool shm = r_.shm();
  if (!r_.quiet || !r_.json) summary("total:", s.rateHz(), 0);
  if (r_.json) return;
  if (shm && (s.overruns || s.reopens || s.invalid))
    std::fprintf(out_, "  overruns %llu  reopens %llu  invalid %llu\n",
                 static_cast<unsigned long long>(s.overruns),
                 static_cast<unsigned long long>(s.reopens),
                 static_cast<unsigned long long>(s.invalid));
  if (!shm && (s.decode_errors || s.other_messages || s.no_timestamp))
    std::fprintf(out_, "  decode errors %llu  other messages %llu  without timestamp %llu\n",
                 static_cast<unsigned long long>(s.decode_errors),
                 static_cast<unsigned long long>(s.other_messages),
                 static_cast<unsigned long long>(s.no_timestamp));
  if (shm) {
    std::fprintf(out_, "  daemon's share (t_pub - t_ns): ");
    printLatency(out_, s.publish_latency_ms.summarize());
    std::fputc('\n', out_);
  }
}

void ListenPrinter::json(int64_t t0) const {
  const PoseListenerStats& s = listener_.stats();
  std::printf("{\"source\": \"%s\", \"address\": \"%s\", \"count\": %llu, \"rate_hz\": %.3f, ",
              r_.source_name, listener_.options().address.c_str(),
              static_cast<unsigned long long>(s.received), s.rateHz());
  std::printf("\"seconds\": %.3f, \"missed\": %llu, ", double(PoseListener::nowNs() - t0) * 1e-9,
              static_cast<unsigned long long>(s.missed));
  jsonLatency(stdout, "latency_ms", s.latency_ms.summarize());
  if (r_.shm()) {
    std::printf(", ");
    jsonLatency(stdout, "publish_latency_ms", s.publish_latency_ms.summarize());
    std::printf(", \"overruns\": %llu, \"reopens\": %llu, \"invalid\": %llu, \"status\": {",
                static_cast<unsigned long long>(s.overruns),
                static_cast<unsigned long long>(s.reopens),
                static_cast<unsigned long long>(s.invalid));
    for (uint32_t k = 0; k < 4; ++k)
      std::printf("%s\"%s\": %llu", k ? ", " : "", statusName(k),
                  static_cast<unsigned long long>(s.status[k]));
    std::printf("}");
  } else {
    std::printf(", \"decode_errors\": %llu, \"other_messages\": %llu",
                static_cast<unsigned long long>(s.decode_errors),
                static_cast<unsigned long long>(s.other_messages));
  }
  std::printf("}\n");
}

// Polls until the time is up, Ctrl-C or the source closes; a summary each second.
void receive(const ListenRequest& r, PoseListener& listener, ListenPrinter& printer, int64_t t0) {
  const int64_t end = r.timed ? t0 + int64_t(r.seconds * 1e9) : INT64_MAX;
  int64_t next_summary = t0 + 1'000'000'000, window_start = t0;
  size_t window_first = 0;
  uint64_t window_count = 0;
  PoseListener::State shown = PoseListener::State::kReceiving;
  std::string shown_message;
  auto onPose = [&](const ReceivedPose& p) { printer.pose(p); };
  while (!g_stop) {
    const int64_t now = PoseListener::nowNs();
    if (now >= end) break;
    listener.poll(std::min<int64_t>({end - now, next_summary - now, 100'000'000}), onPose);
    const PoseListener::State st = listener.state();
    if (st != shown || listener.stateMessage() != shown_message) {
      if (!listener.stateMessage().empty())
        std::fprintf(stderr, "trocar listen: %s\n", listener.stateMessage().c_str());
      shown = st;
      shown_message = listener.stateMessage();
    }
    if (st == PoseListener::State::kClosed) break;
    const int64_t t = PoseListener::nowNs();
    if (t < next_summary) continue;
    const PoseListenerStats& s = listener.stats();
    if (!r.quiet) {
      char label[32];
      std::snprintf(label, sizeof(label), "[%6.1f s]", double(t - t0) * 1e-9);
      printer.summary(label, double(s.received - window_count) / (double(t - window_start) * 1e-9),
                      window_first);
    }
    window_start = t;
    window_count = s.received;
    window_first = s.latency_ms.size();
    next_summary += 1'000'000'000;
    if (next_summary <= t) next_summary = t + 1'000'000'000;
  }
  std::fflush(printer.out());
}

}  // namespace

int listen(int argc, char** argv) {
  std::string shm_arg;
  std::vector<char*> av = withShmDefault(argc, argv, &shm_arg);
  const Args a(int(av.size()), av.data(), 2,
               {"shm", "udp", "igtl", "seconds", "latency-csv", "owner"},
               {"help", "all", "quiet", "json"});
  if (a.has("help")) {
    std::fputs(kUsage, stdout);
    return 0;
  }
  const ListenRequest r = parseRequest(a);
  PoseListener listener(r.o);
  ListenPrinter printer(r, listener);

  struct sigaction sa {};
  sa.sa_handler = onSignal;  // no SA_RESTART: poll and nanosleep return at once
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);

  const int64_t t0 = PoseListener::nowNs();
  if (listener.state() == PoseListener::State::kReceiving && !r.quiet)
    std::fprintf(printer.out(), "listening on %s %s\n", r.source_name,
                 r.o.source == PoseListenerOptions::Source::kUdp
                     ? (r.o.address + " (port " + std::to_string(listener.port()) + ")").c_str()
                     : listener.options().address.c_str());
  receive(r, listener, printer, t0);

  const PoseListenerStats& s = listener.stats();
  // Documented choice: a segment that never appears is an error only when a time limit was
  // given; without one we wait (the daemon may start later) until Ctrl-C.
  if (r.shm() && s.received == 0 && s.reopens == 0 &&
      listener.state() == PoseListener::State::kWaiting && r.timed && !g_stop)
    throw InputError("shared memory " + listener.options().address + " did not appear within " +
                     r.seconds_arg + " s (is trocard running, is the name right?)");
  printer.totals();
  if (r.json) printer.json(t0);
  std::fflush(stdout);
  if (listener.state() == PoseListener::State::kClosed)
    throw std::runtime_error(listener.stateMessage() + " after " + std::to_string(s.received) +
                             " poses");
  if (s.received == 0) {
    std::fprintf(stderr, "trocar listen: no poses received\n");
    return 1;
  }
  return 0;
}

}  // namespace trocar::cli
