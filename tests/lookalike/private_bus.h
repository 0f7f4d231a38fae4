#pragma once
// A private dbus-daemon for one test, standing in for the system bus: launched with a generated
// config (everyone may own, send and receive; optionally nobody may send to org.bluez, as a
// system bus whose policy file leaves us out), its address exported as DBUS_SYSTEM_BUS_ADDRESS
// (which sd-bus honours) and the previous value restored, killed and reaped on destruction.
#include <sys/types.h>

#include <string>

namespace trocar {

struct PrivateBusOptions {
  bool deny_send_to_bluez = false;  ///< a policy refusing method calls to org.bluez
};

class PrivateBus {
 public:
  explicit PrivateBus(PrivateBusOptions options = {});
  ~PrivateBus();
  PrivateBus(const PrivateBus&) = delete;
  PrivateBus& operator=(const PrivateBus&) = delete;

  /// dbus-daemon is installed (tests GTEST_SKIP otherwise).
  static bool available();
  /// The daemon runs and printed its address; else error() says why.
  bool ok() const { return !address_.empty(); }
  const std::string& error() const { return error_; }
  const std::string& address() const { return address_; }

 private:
  bool launch(const std::string& config_path);
  std::string dir_, address_, error_, saved_env_;
  bool had_env_ = false;
  pid_t pid_ = -1;
};

}  // namespace trocar
