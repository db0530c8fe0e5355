// The report's 15-state layout (docs/algorithm.md §0.1) by the names the tests use.
#pragma once

#include "insfusion/error_model.hpp"

namespace insfusion {
using L15 = Layout15;
using StateMat = L15::Mat;
using StateVec = L15::Vec;
using NoiseInputMat = L15::NoiseInput;
using NoiseDensityVec = L15::NoiseVec;
constexpr int kNumStates = L15::kSize, kPos = L15::kPos, kVel = L15::kVel, kAtt = L15::kAtt,
              kGyroBias = L15::kGyroBias, kAccelBias = L15::kAccelBias;
constexpr int kNoiseGyro = L15::kNoiseGyro, kNoiseAccel = L15::kNoiseAccel,
              kNoiseGyroBias = L15::noise_of(kGyroBias), kNoiseAccelBias = L15::noise_of(kAccelBias);
}  // namespace insfusion
