#include <spdlog/spdlog.h>

#include "daemon/config.h"
#include "daemon/live_source.h"
#include "daemon/realtime.h"
#include "daemon/replay_source.h"
#include "daemon/simulator_source.h"

namespace trocar {

std::thread startSourceThread(const SourceSinks& sinks,
                              std::function<void(const SourceSinks&)> run) {
  return std::thread([sinks, run = std::move(run)] {
    std::string why;
    if (sinks.priority > 0 && !makeCurrentThreadRealtime(sinks.priority, -1, &why))
      spdlog::debug("source thread: {}; normal scheduling", why);
    run(sinks);
  });
}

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
