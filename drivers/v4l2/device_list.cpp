#include "drivers/v4l2/device_list.h"

#include <fcntl.h>
#include <linux/videodev2.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "drivers/v4l2/pixel_format.h"

namespace trocar {
namespace {

std::string text(const uint8_t* s, size_t n) {
  return std::string(reinterpret_cast<const char*>(s),
                     strnlen(reinterpret_cast<const char*>(s), n));
}

std::string jsonString(const std::string& s) {
  std::string o = "\"";
  for (const char c : s) {
    if (c == '"' || c == '\\') {
      o += '\\';
      o += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      char b[8];
      std::snprintf(b, sizeof(b), "\\u%04x", c);
      o += b;
    } else {
      o += c;
    }
  }
  return o + "\"";
}

std::string rate(double fps) {
  char b[32];
  std::snprintf(b, sizeof(b), "%g", std::round(fps * 1000) / 1000);
  return b;
}

void listSizes(V4l2Sys& sys, int fd, DeviceListing::Format* f) {
  for (uint32_t i = 0; i < 64; ++i) {
    v4l2_frmsizeenum s{};
    s.index = i;
    s.pixel_format = f->fourcc;
    if (xioctl(sys, fd, VIDIOC_ENUM_FRAMESIZES, &s) < 0) break;
    DeviceListing::Size size;
    if (s.type == V4L2_FRMSIZE_TYPE_DISCRETE) {
      size.width = static_cast<int>(s.discrete.width);
      size.height = static_cast<int>(s.discrete.height);
    } else {  // stepwise / continuous: report the largest
      size.width = static_cast<int>(s.stepwise.max_width);
      size.height = static_cast<int>(s.stepwise.max_height);
    }
    for (uint32_t j = 0; j < 32; ++j) {
      v4l2_frmivalenum iv{};
      iv.index = j;
      iv.pixel_format = f->fourcc;
      iv.width = static_cast<uint32_t>(size.width);
      iv.height = static_cast<uint32_t>(size.height);
      if (xioctl(sys, fd, VIDIOC_ENUM_FRAMEINTERVALS, &iv) < 0) break;
      const v4l2_fract& t = iv.type == V4L2_FRMIVAL_TYPE_DISCRETE ? iv.discrete : iv.stepwise.min;
      if (t.numerator > 0) size.fps.push_back(static_cast<double>(t.denominator) / t.numerator);
      if (iv.type != V4L2_FRMIVAL_TYPE_DISCRETE) break;
    }
    f->sizes.push_back(size);
    if (s.type != V4L2_FRMSIZE_TYPE_DISCRETE) break;
  }
}

}  // namespace

bool DeviceListing::usable() const {
  if (!error.empty() || !capture || !streaming) return false;
  return std::any_of(formats.begin(), formats.end(), [](const Format& f) { return f.supported; });
}

DeviceListing probeDevice(V4l2Sys& sys, const std::string& path) {
  DeviceListing d;
  d.path = path;
  const int fd = sys.open(path.c_str(), O_RDWR | O_NONBLOCK);
  if (fd < 0) {
    d.error = std::string("cannot open: ") + std::strerror(errno) +
              (errno == EACCES ? " (add the user to group video)" : "");
    return d;
  }
  v4l2_capability cap{};
  if (xioctl(sys, fd, VIDIOC_QUERYCAP, &cap) < 0) {
    d.error = std::string("not a V4L2 device: ") + std::strerror(errno);
    sys.close(fd);
    return d;
  }
  d.driver = text(cap.driver, sizeof(cap.driver));
  d.card = text(cap.card, sizeof(cap.card));
  d.bus = text(cap.bus_info, sizeof(cap.bus_info));
  const uint32_t caps =
      (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
  d.capture = (caps & V4L2_CAP_VIDEO_CAPTURE) != 0;
  d.streaming = (caps & V4L2_CAP_STREAMING) != 0;
  for (uint32_t i = 0; d.capture && i < 64; ++i) {
    v4l2_fmtdesc e{};
    e.index = i;
    e.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (xioctl(sys, fd, VIDIOC_ENUM_FMT, &e) < 0) break;
    DeviceListing::Format f;
    f.fourcc = e.pixelformat;
    f.description = text(e.description, sizeof(e.description));
    PixelFormat p;
    f.supported = fromFourcc(e.pixelformat, &p);
    listSizes(sys, fd, &f);
    d.formats.push_back(f);
  }
  sys.close(fd);
  return d;
}

std::vector<std::string> videoNodes() {
  std::vector<std::pair<int, std::string>> found;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator("/dev", ec)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("video", 0) != 0 || name.size() == 5 ||
        name.find_first_not_of("0123456789", 5) != std::string::npos)
      continue;
    found.push_back({std::stoi(name.substr(5)), e.path().string()});
  }
  std::sort(found.begin(), found.end());
  std::vector<std::string> out;
  for (const auto& f : found) out.push_back(f.second);
  return out;
}

void findAliases(std::vector<DeviceListing>* listings) {
  for (const char* dir : {"/dev/v4l/by-id", "/dev/v4l/by-path"}) {
    std::error_code ec;
    for (const auto& e : std::filesystem::directory_iterator(dir, ec)) {
      const auto target = std::filesystem::canonical(e.path(), ec);
      if (ec) continue;
      for (DeviceListing& d : *listings)
        if (target == std::filesystem::path(d.path)) d.aliases.push_back(e.path().string());
    }
  }
}

std::string describe(const DeviceListing& d) {
  std::string s = d.path;
  for (const std::string& a : d.aliases) s += "\n  alias   " + a;
  if (!d.error.empty()) return s + "\n  error   " + d.error + "\n";
  s += "\n  card    " + d.card + " (driver " + d.driver + ", bus " + d.bus + ")";
  s += std::string("\n  stream  ") + (d.usable()     ? "yes"
                                      : !d.capture   ? "no: not a video capture node"
                                      : !d.streaming ? "no: no streaming I/O"
                                                     : "no: no format trocar converts");
  for (const DeviceListing::Format& f : d.formats) {
    s += "\n  format  " + fourccString(f.fourcc) + " (" + f.description + ")" +
         (f.supported ? "" : " [not supported]");
    for (const DeviceListing::Size& z : f.sizes) {
      s += "\n          " + std::to_string(z.width) + "x" + std::to_string(z.height);
      for (size_t i = 0; i < z.fps.size(); ++i) s += (i ? ", " : " @ ") + rate(z.fps[i]);
      if (!z.fps.empty()) s += " Hz";
    }
  }
  return s + "\n";
}

std::string toJson(const DeviceListing& d) {
  std::string s = "{\"path\":" + jsonString(d.path) + ",\"aliases\":[";
  for (size_t i = 0; i < d.aliases.size(); ++i) s += (i ? "," : "") + jsonString(d.aliases[i]);
  s += "],\"error\":" + jsonString(d.error) + ",\"driver\":" + jsonString(d.driver) +
       ",\"card\":" + jsonString(d.card) + ",\"bus\":" + jsonString(d.bus) +
       ",\"capture\":" + (d.capture ? "true" : "false") +
       ",\"streaming\":" + (d.streaming ? "true" : "false") +
       ",\"usable\":" + (d.usable() ? "true" : "false") + ",\"formats\":[";
  for (size_t i = 0; i < d.formats.size(); ++i) {
    const DeviceListing::Format& f = d.formats[i];
    s += std::string(i ? "," : "") + "{\"fourcc\":" + jsonString(fourccString(f.fourcc)) +
         ",\"description\":" + jsonString(f.description) +
         ",\"supported\":" + (f.supported ? "true" : "false") + ",\"sizes\":[";
    for (size_t j = 0; j < f.sizes.size(); ++j) {
      s += std::string(j ? "," : "") + "{\"width\":" + std::to_string(f.sizes[j].width) +
           ",\"height\":" + std::to_string(f.sizes[j].height) + ",\"fps\":[";
      for (size_t k = 0; k < f.sizes[j].fps.size(); ++k)
        s += (k ? "," : "") + rate(f.sizes[j].fps[k]);
      s += "]}";
    }
    s += "]}";
  }
  return s + "]}";
}

}  // namespace trocar
