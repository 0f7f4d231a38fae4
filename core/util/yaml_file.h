#pragma once
// Small input files (configurations, options) read strictly, as trocard reads its own: anything
// but a regular file is refused before a byte is read (a FIFO would block for ever, /dev/zero
// never end, a directory read as empty), and so is one too large to be what it should; a YAML
// file holds one document (YAML::LoadFile silently drops a second). Errors are InputError
// naming the file, and the line where there is one.
#include <yaml-cpp/yaml.h>

#include <cstddef>
#include <string>

namespace trocar {

/// The whole file. `what` is what it should be ("configuration"), for the size message.
std::string readRegularFile(const std::string& path, const std::string& what,
                            size_t max_bytes = size_t{16} << 20);

/// The one YAML document of a file read by readRegularFile (an empty file: a null node).
YAML::Node loadYamlDocument(const std::string& path, const std::string& what);

}  // namespace trocar
