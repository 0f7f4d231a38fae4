// trocar info: reads a sequence back with the streaming reader and prints what it holds.
#include <cstdio>
#include <map>
#include <string>

#include "core/io/euroc.h"
#include "core/util/error.h"
#include "tools/trocar/args.h"
#include "tools/trocar/commands.h"

namespace trocar::cli {

namespace {
struct Span {
  int64_t n = 0, first = 0, last = 0;
  void add(int64_t t) {
    if (n++ == 0) first = t;
    last = t;
  }
  double rate() const { return n > 1 ? (n - 1) / ((last - first) * 1e-9) : 0; }
};
}  // namespace

int info(int argc, char** argv) {
  const Args a(argc, argv, 2, {}, {"help", "check-images"});
  if (a.has("help") || a.positional().size() != 1) {
    std::fputs(
        "usage: trocar info SEQUENCE_DIR [--check-images]\n\n"
        "Streams through a EuRoC-layout sequence and prints its streams, rates and\n"
        "calibration; --check-images also decodes every image.\n",
        a.has("help") ? stdout : stderr);
    return a.has("help") ? 0 : 2;
  }
  EurocReader r(a.positional()[0]);
  const SequenceCalibration& c = r.calibration();
  std::map<std::string, Span> spans;
  SequenceEvent e;
  StereoFrame frame;
  while (r.next(&e)) {
    switch (e.kind) {
      case SequenceEvent::Kind::kFrame:
        spans["cam0+cam1"].add(e.t_ns);
        if (a.has("check-images")) r.loadFrame(e, &frame);
        break;
      case SequenceEvent::Kind::kImu:
        spans["imu" + std::to_string(e.imu.imu)].add(e.t_ns);
        break;
      case SequenceEvent::Kind::kMag:
        spans["mag" + std::to_string(e.mag.imu)].add(e.t_ns);
        break;
      case SequenceEvent::Kind::kIr:
        spans["ir0"].add(e.t_ns);
        break;
    }
  }
  GroundTruthSample g;
  while (r.nextGroundTruth(&g)) spans["groundtruth"].add(g.t_ns);
  std::printf("sequence %s\n", a.positional()[0].c_str());
  std::printf("  cam0 %dx%d fx %.1f, baseline %.2f mm, shaft d_c [%.3f %.3f %.3f]\n",
              c.rig.cam0.width, c.rig.cam0.height, c.rig.cam0.fx,
              c.rig.T_c0_c1.translation().norm() * 1e3, c.constraint.d_c().x(),
              c.constraint.d_c().y(), c.constraint.d_c().z());
  for (size_t k = 0; k < c.imus.size(); ++k) {
    std::printf("  imu%zu at %.1f cm from c0, time offset %.0f ms\n", k,
                c.imus[k].T_c_i.translation().norm() * 100, c.imus[k].time_offset_ns * 1e-6);
  }
  for (const auto& [name, s] : spans) {
    std::printf("  %-12s %7lld samples  %8.2f Hz  %.3f s\n", name.c_str(),
                static_cast<long long>(s.n), s.rate(), (s.last - s.first) * 1e-9);
  }
  return 0;
}

}  // namespace trocar::cli
