// trocar calibrate camera: the stereo rig (both eyes' pinhole and radial-tangential intrinsics
// and T_c0_c1) from a recording of a chessboard moved under the scope (the paper's §V-A):
// core/calib/chessboard.h finds the corners, core/calib/stereo_calibration.h fits.
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "core/calib/chessboard.h"
#include "core/calib/stereo_calibration.h"
#include "core/eval/calib_plots.h"
#include "core/io/euroc.h"
#include "core/util/error.h"
#include "tools/trocar/calibrate.h"

namespace trocar::cli {

ChessboardSpec boardSpec(const Args& a) {
  ChessboardSpec s;
  const std::string b = a.get("board", "9x6");
  const size_t x = b.find('x');
  try {
    if (x == std::string::npos) throw std::invalid_argument(b);
    s.squares_x = std::stoi(b.substr(0, x));
    s.squares_y = std::stoi(b.substr(x + 1));
  } catch (const std::exception&) {
    throw InputError("--board: expected COLUMNSxROWS of squares (e.g. 9x6), got '" + b + "'");
  }
  if (s.squares_x < 3 || s.squares_y < 3 || s.squares_x > 40 || s.squares_y > 40)
    throw InputError("--board: 3 to 40 squares each way");
  s.square_m = a.number("square-mm", 5) * 1e-3;
  if (!(s.square_m >= 0.0005 && s.square_m <= 0.1))
    throw InputError("--square-mm: within [0.5, 100]");
  return s;
}

std::vector<SequenceEvent> frameEvents(EurocReader& reader, const std::string& seq) {
  std::vector<SequenceEvent> all;
  SequenceEvent e;
  while (reader.next(&e))
    if (e.kind == SequenceEvent::Kind::kFrame) all.push_back(e);
  if (all.empty()) throw InputError(seq + ": no camera frames");
  return all;
}

namespace {

// The board's corners in up to `frames` frames spread over the recording; the views either
// eye saw it whole in, at most `max_views` of them, spread the same way.
std::vector<BoardView> findBoard(const std::string& seq, const ChessboardSpec& spec, int frames,
                                 int max_views, int* width, int* height, int* examined) {
  EurocReader reader(seq);
  const std::vector<SequenceEvent> all = frameEvents(reader, seq);
  const size_t step = (all.size() + static_cast<size_t>(frames) - 1) / static_cast<size_t>(frames);
  std::vector<BoardView> seen;
  StereoFrame f;
  *examined = 0;
  for (size_t k = 0; k < all.size(); k += step) {
    reader.loadFrame(all[k], &f);
    *width = f.left.width, *height = f.left.height;
    BoardView v;
    v.t_ns = all[k].t_ns;
    detectChessboard(f.left, spec, &v.left);
    detectChessboard(f.right, spec, &v.right);
    ++*examined;
    if (!v.left.empty() || !v.right.empty()) seen.push_back(std::move(v));
  }
  if (static_cast<int>(seen.size()) <= max_views) return seen;
  std::vector<BoardView> spread;
  for (int k = 0; k < max_views; ++k)
    spread.push_back(seen[static_cast<size_t>(k) * seen.size() / static_cast<size_t>(max_views)]);
  return spread;
}

void printEye(const char* name, const PinholeRadtan& c, const Eigen::Matrix<double, 9, 1>& s,
              const PinholeRadtan& before, bool k3) {
  std::printf("  %s  fx %.3f fy %.3f (1 sigma %.3f %.3f)  cx %.3f cy %.3f (1 sigma %.3f %.3f) px\n",
              name, c.fx, c.fy, s(0), s(1), c.cx, c.cy, s(2), s(3));
  std::printf("        k1 %.5f k2 %.5f p1 %.6f p2 %.6f", c.k1, c.k2, c.p1, c.p2);
  if (k3) std::printf(" k3 %.5f", c.k3);
  std::printf("   (the file had fx %.3f, cx %.3f cy %.3f)\n", before.fx, before.cx, before.cy);
}

int usage(bool help) {
  std::fputs(
      "usage: trocar calibrate camera RECORDING --out FILE [--calibration FILE]\n"
      "                               [--board 9x6] [--square-mm 5] [--k3] [--frames 200]\n"
      "                               [--max-views 40] [--plot PNG]\n\n"
      "The stereo rig (each eye's fx fy cx cy and k1 k2 p1 p2, and T_c0_c1) from a recording\n"
      "of a chessboard moved under the still scope: tilted every way up to 30-40 deg, at\n"
      "different distances, into the corners of the image (`trocar simulate --scenario\n"
      "camera-calibration` records one). Views far worse than the others are dropped. The\n"
      "shaft, the boards and the time offsets are kept as they were.\n\n"
      "  --calibration FILE  the numbers found go into it (default: mav0/trocar.yaml)\n"
      "  --out FILE          the calibration with the numbers found (trocar-calibration-1)\n"
      "  --board CxR         the board's squares, columns x rows (default 9x6)\n"
      "  --square-mm S       a square's side (default 5)\n"
      "  --k3                fit the third radial coefficient too (default: k3 = 0)\n"
      "  --frames N          frames examined, spread over the recording (default 200)\n"
      "  --max-views N       views fitted, spread over those with the board (default 40)\n"
      "  --plot PNG          per-view errors and coverage (default <stem>.camera.png)\n",
      help ? stdout : stderr);
  return help ? 0 : 2;
}

}  // namespace

int calibrateCamera(int argc, char** argv) {
  const Args a(argc, argv, 3,
               {"out", "calibration", "board", "square-mm", "frames", "max-views", "plot"},
               {"help", "k3"});
  if (a.has("help") || a.positional().size() != 1 || !a.has("out")) return usage(a.has("help"));
  const std::string seq = a.positional()[0], out = a.get("out");
  const ChessboardSpec spec = boardSpec(a);
  const long long frames = a.integer("frames", 200), max_views = a.integer("max-views", 40);
  if (frames < 6 || frames > 100000) throw InputError("--frames: within [6, 100000]");
  if (max_views < 6 || max_views > 1000) throw InputError("--max-views: within [6, 1000]");
  SequenceCalibration calib = startingCalibration(a, seq, out);
  int width = 0, height = 0, examined = 0;
  const std::vector<BoardView> views = findBoard(
      seq, spec, static_cast<int>(frames), static_cast<int>(max_views), &width, &height, &examined);
  StereoCalibrationOptions o;
  o.k3 = a.has("k3");
  StereoCalibrationResult r;
  try {
    r = calibrateStereo(views, spec, width, height, o);
  } catch (const InputError& e) {
    throw InputError(seq + ": " + e.what() + " (" + std::to_string(examined) + " frames examined)");
  }
  std::printf(
      "calibrate camera %s: a %dx%d board of %.1f mm squares in %zu of %d frames examined\n",
      seq.c_str(), spec.squares_x, spec.squares_y, spec.square_m * 1e3, views.size(), examined);
  printEye("left ", r.rig.cam0, r.sigma_left, calib.rig.cam0, o.k3);
  printEye("right", r.rig.cam1, r.sigma_right, calib.rig.cam1, o.k3);
  const Eigen::Vector3d t = r.rig.T_c0_c1.translation();
  std::printf("  baseline %.4f mm [%.4f %.4f %.4f] (the file had %.4f)\n", t.norm() * 1e3,
              t.x() * 1e3, t.y() * 1e3, t.z() * 1e3, calib.rig.T_c0_c1.translation().norm() * 1e3);
  int dropped = 0;
  for (const ViewResidual& v : r.views) dropped += v.dropped;
  std::printf(
      "  reprojection RMS: left %.3f px (%d views), right %.3f px (%d), stereo %.3f px (%d); %d "
      "dropped\n",
      r.rms_left_px, r.views_left, r.rms_right_px, r.views_right, r.rms_stereo_px, r.views_stereo,
      dropped);
  if (r.rms_stereo_px > 1.0)
    std::printf(
        "  warning: %.2f px RMS is high for a chessboard: blur, a bent board, or a lens "
        "beyond k1 k2 p1 p2 (try --k3)\n",
        r.rms_stereo_px);
  calib.rig = r.rig;
  writeCalibration(out, calib);
  const std::string png = a.get("plot", stemOf(out) + ".camera.png");
  writeCameraCalibrationPlot(png, r, views);
  std::printf("wrote %s and %s\n", out.c_str(), png.c_str());
  return 0;
}

}  // namespace trocar::cli
