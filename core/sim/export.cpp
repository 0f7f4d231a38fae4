#include "core/sim/export.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "core/io/euroc.h"
#include "core/sim/simulator.h"
#include "core/util/error.h"
#include "core/util/progress.h"

namespace trocar {

SequenceCalibration calibrationOf(const Simulator& sim) {
  SequenceCalibration c;
  c.rig = sim.rig();
  c.camera_rate_hz = sim.scenario().camera.rate_hz;
  c.constraint = sim.constraint();
  c.g_w = gravityWorld();
  c.m_w = sim.field().m_w;
  c.ir_time_offset_ns = sim.irTimeOffsetNs();
  c.T_c_m = sim.T_c_m();
  for (const SimImu& m : sim.imus()) {
    ImuCalibration ic;
    ic.T_c_i = m.T_c_i;
    ic.time_offset_ns = m.time_offset_ns;
    ic.rate_hz = sim.scenario().imu.rate_hz;
    ic.mag_rate_hz = sim.scenario().imu.mag_rate_hz;
    ic.intrinsics = m.intrinsics;
    const auto& e = sim.scenario().imu.calibration_gyro_bias_error_dps;
    ic.intrinsics.b_g += Eigen::Vector3d(e[0], e[1], e[2]) * (M_PI / 180.0);
    ic.noise = m.noise;
    c.imus.push_back(ic);
  }
  return c;
}

namespace {
double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}
}  // namespace

SimulationSummary simulateToEuroc(const Scenario& sc, const std::string& out, bool overwrite,
                                  Progress* progress, const std::atomic<bool>* stop) {
  const auto t0 = std::chrono::steady_clock::now();
  Simulator sim(sc);
  EurocWriter writer(out, calibrationOf(sim), overwrite);
  writer.writeText("scenario.yaml", "# resolved scenario this sequence was simulated from\n" +
                                        scenarioToYaml(sc));
  SimulationSummary s;
  s.duration_s = sc.duration_s;
  std::vector<double> speeds, depths;
  StereoFrame frame;
  double render_s = 0;
  SimEvent e;
  while (sim.next(e)) {
    if (stop && stop->load()) throw InputError("interrupted; " + out + " not written");
    switch (e.kind) {
      case SimEvent::Kind::kFrame: {
        const auto r0 = std::chrono::steady_clock::now();
        sim.renderFrame(e.index, frame);
        render_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - r0).count();
        writer.addFrame(frame);
        GroundTruthSample g;
        g.t_ns = frame.t_ns;
        g.T_w_c0 = sim.T_w_c(frame.t_ns);
        g.T_w_i0 = sim.imus().empty() ? g.T_w_c0 : g.T_w_c0 * sim.imus()[0].T_c_i;
        if (!sim.imus().empty()) {
          g.v_w_i0 = sim.velocity_w_i(0, frame.t_ns);
          const ImuIntrinsics x = sim.imuIntrinsicsAt(0, frame.t_ns);
          g.b_g = x.b_g;
          g.b_a = x.b_a;
        }
        writer.addGroundTruth(g);
        ++s.frames;
        speeds.push_back(sim.omega_c(frame.t_ns).norm() * 180.0 / M_PI);
        const double ins = sim.constraint().depth(g.T_w_c0.inverse());
        s.min_insertion_m = std::min(s.min_insertion_m, ins);
        s.max_insertion_m = std::max(s.max_insertion_m, ins);
        depths.push_back(sim.centreDepth(frame.t_ns));
        const double t = sim.seconds(frame.t_ns);
        for (const Interval& iv : sc.disturbances.occlusions)
          if (t >= iv.start_s && t <= iv.start_s + iv.duration_s) ++s.occluded_frames;
        for (const Interval& iv : sc.disturbances.smoke)
          if (t >= iv.start_s && t <= iv.start_s + iv.duration_s) ++s.smoky_frames;
        if (progress) progress->update(s.frames);
        break;
      }
      case SimEvent::Kind::kImu:
        writer.addImu(e.imu);
        ++s.imu_samples;
        break;
      case SimEvent::Kind::kMag:
        writer.addMag(e.mag);
        ++s.mag_samples;
        break;
      case SimEvent::Kind::kIr:
        writer.addIr(e.ir);
        ++s.ir_poses;
        break;
    }
  }
  writer.commit();
  if (progress) progress->finish();
  s.bytes = writer.bytesWritten();
  s.max_rot_speed_dps = speeds.empty() ? 0 : *std::max_element(speeds.begin(), speeds.end());
  s.median_rot_speed_dps = median(speeds);
  if (!depths.empty()) {
    s.min_tissue_m = *std::min_element(depths.begin(), depths.end());
    s.max_tissue_m = *std::max_element(depths.begin(), depths.end());
    s.median_tissue_m = median(depths);
  }
  s.render_ms_per_pair = s.frames ? 1e3 * render_s / static_cast<double>(s.frames) : 0;
  s.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return s;
}

}  // namespace trocar
