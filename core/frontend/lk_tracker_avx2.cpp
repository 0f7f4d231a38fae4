// The LK kernel for AVX2+FMA CPUs (this file is compiled with -mavx2 -mfma on x86-64; see
// lk_kernels.h for why nothing here may have external linkage but the table).
#include <utility>

#include "core/frontend/lk_kernels.h"

namespace trocar::lk {

#if defined(__AVX2__) && defined(__FMA__)
namespace {
template <int... k>
using Seq = std::integer_sequence<int, k...>;
#include "core/frontend/lk_kernels.inc"
constexpr TrackTable kTable = makeTable(std::make_integer_sequence<int, kWindows>());
}  // namespace
const TrackFn* trackTableAvx2() { return kTable.f; }
#else
const TrackFn* trackTableAvx2() { return nullptr; }
#endif

}  // namespace trocar::lk
