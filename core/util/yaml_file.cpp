#include "core/util/yaml_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstring>
#include <vector>

#include "core/util/error.h"

namespace trocar {

std::string readRegularFile(const std::string& path, const std::string& what, size_t max_bytes) {
  // O_NONBLOCK: opening a FIFO does not wait for a writer (it is refused below).
  const int fd = open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0 && errno == ENOENT) throw InputError(path + ": cannot open");
  if (fd < 0) throw InputError(path + ": cannot open: " + std::strerror(errno));
  const auto refuse = [&](const std::string& why) {
    close(fd);
    throw InputError(path + ": " + why);
  };
  struct stat st {};
  if (fstat(fd, &st) != 0) refuse(std::string("cannot stat: ") + std::strerror(errno));
  if (S_ISDIR(st.st_mode)) refuse("is a directory");
  if (!S_ISREG(st.st_mode)) refuse("not a regular file");
  if (static_cast<uint64_t>(st.st_size) > max_bytes)
    refuse("larger than " + std::to_string(max_bytes >> 20) + " MiB: not a " + what);
  std::string text(static_cast<size_t>(st.st_size), '\0');
  size_t got = 0;
  while (got < text.size()) {
    const ssize_t n = read(fd, text.data() + got, text.size() - got);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) refuse(std::string("cannot read: ") + std::strerror(errno));
    if (n == 0) break;
    got += static_cast<size_t>(n);
  }
  close(fd);
  text.resize(got);
  return text;
}

YAML::Node loadYamlDocument(const std::string& path, const std::string& what) {
  const std::string text = readRegularFile(path, what);
  std::vector<YAML::Node> docs;
  try {
    docs = YAML::LoadAll(text);
  } catch (const YAML::ParserException& e) {
    throw InputError(where(path, e.mark.line + 1) + ": " + e.msg);
  }
  if (docs.size() > 1)
    throw InputError(where(path, docs[1].Mark().line + 1) +
                     ": a second YAML document: one document per file (remove the '---')");
  return docs.empty() ? YAML::Node() : docs[0];
}

}  // namespace trocar
