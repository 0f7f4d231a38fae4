#pragma once
// Runs a command line in a shell for the CLI tests: its exit code and stdout + stderr.
#include <sys/wait.h>

#include <cstdio>
#include <string>

namespace trocar {

struct CommandResult {
  int code = -1;  ///< the exit code; -1 when it did not exit (a signal)
  std::string out;
};

inline CommandResult runCommand(const std::string& cmd) {
  CommandResult r;
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  char buf[4096];
  while (p && fgets(buf, sizeof(buf), p)) r.out += buf;
  const int st = p ? pclose(p) : -1;
  r.code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

}  // namespace trocar
