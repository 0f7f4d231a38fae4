#include "drivers/metamotion/metawear_link.h"

namespace trocar {

const char* toString(LinkFault f) {
  switch (f) {
    case LinkFault::kNone: return "ok";
    case LinkFault::kNoService: return "no service";
    case LinkFault::kNoAdapter: return "no adapter";
    case LinkFault::kAdapterOff: return "adapter off";
    case LinkFault::kNotFound: return "not found";
    case LinkFault::kPermission: return "permission denied";
    case LinkFault::kRefused: return "refused";
    case LinkFault::kLost: return "disconnected";
    case LinkFault::kTimeout: return "timeout";
    case LinkFault::kProtocol: return "protocol";
    case LinkFault::kCancelled: return "cancelled";
  }
  return "?";
}

}  // namespace trocar
