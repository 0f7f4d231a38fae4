#pragma once
// OdometryOptions from YAML: the one key table shared by `trocar replay --config` (a file of
// flat keys) and trocard's `odometry:` map, so both accept the same keys with the same checks.
// yaml-cpp appears here only because the caller hands over a node of its own document.
#include <yaml-cpp/yaml.h>

#include <string>
#include <vector>

#include "core/odometry/odometry.h"

namespace trocar {

/// Applies the flat keys of `map` (`min_inliers: 30`, `lk.window: 25`, `variant: V3`, ...) to
/// `*o`; keys not given keep their values. A null node changes nothing. An unknown key or a
/// wrong type throws InputError "FILE:LINE: PREFIXKEY: unknown option|wrong type", LINE being
/// the key's; `key_prefix` (e.g. "odometry.") is prepended to the key in messages.
void applyOdometryOptions(const YAML::Node& map, const std::string& file,
                          const std::string& key_prefix, OdometryOptions* o);

/// The table's keys (including "variant") whose values differ between `a` and `b`.
std::vector<std::string> odometryOptionsDiff(const OdometryOptions& a, const OdometryOptions& b);

/// Every key applyOdometryOptions accepts, in table order.
std::vector<std::string> odometryOptionKeys();

}  // namespace trocar
