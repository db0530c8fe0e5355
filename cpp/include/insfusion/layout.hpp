// The error-state layout (docs/algorithm.md §0.1): five blocks always, then the optional ones in a
// fixed order, each three wide,
//   x = [dr, dv, phi, x_bg, x_ba | x_mb (magnetometer bias) | x_fe (field error) | x_sg, x_sa (scale)]
// chosen at compile time by three flags: sizes 15, 18, 21, 24, 27. An absent block has the index
// kAbsent, and at<Index>() refuses it at compile time: the code cannot index past its layout.
#pragma once

#include <Eigen/Core>

namespace insfusion {

constexpr int kAbsent = -1;
constexpr int kBaseStates = 15;
constexpr int kMaxStates = 27;

template <bool MagBias, bool FieldError, bool ScaleFactors>
struct StateLayout {
  static constexpr bool kHasMagBias = MagBias;
  static constexpr bool kHasFieldError = FieldError;
  static constexpr bool kHasScaleFactors = ScaleFactors;

  static constexpr int kPos = 0, kVel = 3, kAtt = 6, kGyroBias = 9, kAccelBias = 12;
  static constexpr int kMagBias = MagBias ? kBaseStates : kAbsent;
  static constexpr int kFieldError = FieldError ? kBaseStates + 3 * MagBias : kAbsent;
  static constexpr int kGyroScale = ScaleFactors ? kBaseStates + 3 * (MagBias + FieldError) : kAbsent;
  static constexpr int kAccelScale = ScaleFactors ? kGyroScale + 3 : kAbsent;
  static constexpr int kSize = kBaseStates + 3 * (MagBias + FieldError) + 6 * ScaleFactors;
  // F's navigation rows reach the base states and these last columns (the scale blocks), no others
  // (kalman.hpp's structured products: Lead = kBaseStates, Trail = kDynamicsTrail).
  static constexpr int kDynamicsTrail = 6 * ScaleFactors;

  // Noise inputs (§4): white gyro and accelerometer noise, then one driving noise per
  // Gauss-Markov block, in state order: the noise of the block at state index i is at i - 3.
  static constexpr int kNoiseGyro = 0, kNoiseAccel = 3;
  static constexpr int kNumNoises = kSize - 3;
  static constexpr int noise_of(int state_block) { return state_block - 3; }

  using Vec = Eigen::Matrix<double, kSize, 1>;
  using Mat = Eigen::Matrix<double, kSize, kSize>;
  using NoiseInput = Eigen::Matrix<double, kSize, kNumNoises>;
  using NoiseVec = Eigen::Matrix<double, kNumNoises, 1>;
};

/// The index of a block that must be present (a compile-time error otherwise).
template <int Index>
constexpr int at() {
  static_assert(Index >= 0, "this block is not part of the state layout");
  return Index;
}

using Layout15 = StateLayout<false, false, false>;

/// Which optional blocks a filter carries (the runtime side of the choice).
struct LayoutFlags {
  bool mag_bias = false;
  bool field_error = false;
  bool scale_factors = false;
};

/// Every layout, as X(mag_bias, field_error, scale_factors): the list the library instantiates
/// (cpp/src/navigator_instance.cpp.in) and with_layout() dispatches over.
#define INSFUSION_FOR_EACH_LAYOUT(X) \
  X(false, false, false) X(true, false, false) X(false, true, false) X(true, true, false) \
  X(false, false, true) X(true, false, true) X(false, true, true) X(true, true, true)

/// Call f(Layout{}) with the compile-time layout of the flags; returns what f returns.
template <typename Fn>
decltype(auto) with_layout(const LayoutFlags& flags, Fn&& f) {
  const int code = int(flags.mag_bias) | int(flags.field_error) << 1 | int(flags.scale_factors) << 2;
  switch (code) {
    case 0: return f(StateLayout<false, false, false>{});
    case 1: return f(StateLayout<true, false, false>{});
    case 2: return f(StateLayout<false, true, false>{});
    case 3: return f(StateLayout<true, true, false>{});
    case 4: return f(StateLayout<false, false, true>{});
    case 5: return f(StateLayout<true, false, true>{});
    case 6: return f(StateLayout<false, true, true>{});
    default: return f(StateLayout<true, true, true>{});
  }
}

/// The size n of the layout the flags choose.
inline int state_size(const LayoutFlags& flags) {
  return with_layout(flags, [](auto layout) { return decltype(layout)::kSize; });
}

}  // namespace insfusion
