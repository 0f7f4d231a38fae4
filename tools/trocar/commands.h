#pragma once
// trocar's subcommands; each returns the process exit code.
namespace trocar::cli {
int simulate(int argc, char** argv);
int info(int argc, char** argv);
int eval(int argc, char** argv);
int replay(int argc, char** argv);
}  // namespace trocar::cli
