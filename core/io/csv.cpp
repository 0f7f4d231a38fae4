#include "core/io/csv.h"

#include <charconv>
#include <cmath>

#include "core/util/error.h"

namespace trocar {

CsvReader::CsvReader(const std::string& path, int min_fields, int max_fields)
    : path_(path), in_(path), min_fields_(min_fields),
      max_fields_(max_fields < 0 ? min_fields : max_fields) {
  if (!in_) throw InputError(path + ": cannot open");
}

bool CsvReader::nextLine(std::vector<std::string>* fields) {
  while (std::getline(in_, buf_)) {
    ++line_;
    if (!buf_.empty() && buf_.back() == '\r') buf_.pop_back();
    size_t first = buf_.find_first_not_of(" \t");
    if (first == std::string::npos || buf_[first] == '#') continue;
    fields->clear();
    size_t start = 0;
    while (true) {
      const size_t comma = buf_.find(',', start);
      std::string f = buf_.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
      const size_t a = f.find_first_not_of(" \t"), b = f.find_last_not_of(" \t");
      fields->push_back(a == std::string::npos ? std::string() : f.substr(a, b - a + 1));
      if (comma == std::string::npos) break;
      start = comma + 1;
    }
    const int n = static_cast<int>(fields->size());
    if (n < min_fields_ || n > max_fields_) {
      throw InputError(where(path_, line_) + ": expected " + std::to_string(min_fields_) +
                       (max_fields_ != min_fields_ ? "-" + std::to_string(max_fields_) : "") +
                       " fields, found " + std::to_string(n));
    }
    return true;
  }
  if (in_.bad()) throw InputError(path_ + ": read error");
  return false;
}

bool CsvReader::nextText(int64_t* t_ns, std::vector<std::string>* fields) {
  if (!nextLine(fields)) return false;
  const std::string& s = fields->front();
  int64_t t = 0;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), t);
  if (r.ec != std::errc() || r.ptr != s.data() + s.size()) {
    throw InputError(where(path_, line_) + ": field 1 (timestamp [ns]) '" + s +
                     "' is not an integer");
  }
  if (t <= last_t_) {
    throw InputError(where(path_, line_) + ": timestamp " + s + " does not increase (previous " +
                     std::to_string(last_t_) + ")");
  }
  last_t_ = t;
  *t_ns = t;
  fields->erase(fields->begin());
  return true;
}

bool CsvReader::next(int64_t* t_ns, std::vector<double>* values) {
  std::vector<std::string> fields;
  if (!nextText(t_ns, &fields)) return false;
  values->resize(fields.size());
  for (size_t i = 0; i < fields.size(); ++i) {
    const std::string& s = fields[i];
    double v = 0;
    const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
    if (r.ec != std::errc() || r.ptr != s.data() + s.size() || s.empty()) {
      throw InputError(where(path_, line_) + ": field " + std::to_string(i + 2) + " '" + s +
                       "' is not a number");
    }
    if (!std::isfinite(v)) {
      throw InputError(where(path_, line_) + ": field " + std::to_string(i + 2) +
                       " is not finite (" + s + ")");
    }
    (*values)[i] = v;
  }
  return true;
}

std::string formatDouble(double v) {
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

}  // namespace trocar
