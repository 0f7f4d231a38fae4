#include "daemon/config.h"
#include "daemon/live_source.h"
#include "daemon/replay_source.h"
#include "daemon/simulator_source.h"

namespace trocar {

std::unique_ptr<Source> makeSource(const SourceConfig& c) {
  switch (c.kind) {
    case SourceKind::kReplay:
      return std::make_unique<ReplaySource>(c.replay);
    case SourceKind::kLive:
      return std::make_unique<LiveSource>(c.live, c.simulator);
    case SourceKind::kSimulator:
      break;
  }
  return std::make_unique<SimulatorSource>(c.simulator);
}

}  // namespace trocar
