#pragma once
// Streaming reader of EuRoC-style CSV files (`#` header lines, comma separated, first column
// an int64 nanosecond stamp). Holds one line at a time; every error names file and line.
#include <cstdint>
#include <fstream>
#include <string>
#include <vector>

namespace trocar {

class CsvReader {
 public:
  /// `min_fields`: columns a row must have (extra columns are an error too unless `max_fields`).
  CsvReader(const std::string& path, int min_fields, int max_fields = -1);

  /// Next data row: stamp and the remaining numeric columns. False at end of file.
  /// Throws InputError on a malformed row, a non-finite value or a stamp that does not increase.
  bool next(int64_t* t_ns, std::vector<double>* values);
  /// Same, but the columns after the stamp are returned as text (e.g. file names).
  bool nextText(int64_t* t_ns, std::vector<std::string>* fields);

  const std::string& path() const { return path_; }
  int line() const { return line_; }

 private:
  bool nextLine(std::vector<std::string>* fields);
  std::string path_;
  std::ifstream in_;
  int line_ = 0;
  int min_fields_, max_fields_;
  int64_t last_t_ = INT64_MIN;
  std::string buf_;
};

/// Formats a double with enough digits to round-trip (shortest form).
std::string formatDouble(double v);

}  // namespace trocar
