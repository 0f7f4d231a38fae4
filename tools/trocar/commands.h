#pragma once
#include <string>

namespace trocar {
struct OdometryOptions;
}
// trocar's subcommands; each returns the process exit code.
namespace trocar::cli {
int simulate(int argc, char** argv);
int info(int argc, char** argv);
int eval(int argc, char** argv);
int replay(int argc, char** argv);
int view(int argc, char** argv);
int study(int argc, char** argv);
int listen(int argc, char** argv);
int record(int argc, char** argv);
int devices(int argc, char** argv);
int imuProbe(int argc, char** argv);
int exportCommand(int argc, char** argv);
int calibrate(int argc, char** argv);
/// Odometry options from a flat YAML file (replay.cpp); InputError names file, line and key.
void loadOdometryOptions(const std::string& path, OdometryOptions* o);
}  // namespace trocar::cli
