#pragma once
// What `trocar calibrate`'s subcommands share (calibrate.cpp, calibrate_imu.cpp).
#include <string>
#include <vector>

#include "core/calib/chessboard.h"
#include "core/io/calibration.h"
#include "core/io/euroc.h"
#include "tools/trocar/args.h"

namespace trocar::cli {

/// The stem of `out` without its .yaml/.yml, for the files written beside it.
std::string stemOf(const std::string& out);
/// The calibration the numbers found are written into (--calibration, else the recording's),
/// with --out checked and its directory made first.
SequenceCalibration startingCalibration(const Args& a, const std::string& seq,
                                        const std::string& out);

/// --board COLUMNSxROWS (squares, default 9x6) and --square-mm (default 5); InputError names
/// the option.
ChessboardSpec boardSpec(const Args& a);

/// The recording's camera frames (read through `reader`), in order; InputError without any.
std::vector<SequenceEvent> frameEvents(EurocReader& reader, const std::string& seq);

int calibrateImu(int argc, char** argv);
int calibrateMag(int argc, char** argv);
int calibrateCamera(int argc, char** argv);
int calibrateImport(int argc, char** argv);
int calibrateExport(int argc, char** argv);

}  // namespace trocar::cli
