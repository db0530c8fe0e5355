// WGS-84 Earth model: meridian and prime-vertical radii, Somigliana normal gravity with the
// height term, Earth rate and transport rate in NED (docs/algorithm.md §1).
//   M = a(1-e2)/(1-e2 sin^2 L)^1.5,  N = a/sqrt(1-e2 sin^2 L)
//   gamma = gamma_e (1 + k sin^2 L)/sqrt(1-e2 sin^2 L) * (1 - 2/a (1+f+m-2f sin^2 L) h + 3h^2/a^2)
#pragma once

#include <Eigen/Core>
#include <cmath>

namespace insfusion {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

namespace wgs84 {
constexpr double kA = 6378137.0;                       // semi-major axis, m
constexpr double kF = 1.0 / 298.257223563;             // flattening
constexpr double kE2 = kF * (2.0 - kF);                // first eccentricity squared
constexpr double kB = kA * (1.0 - kF);                 // semi-minor axis, m
constexpr double kOmegaE = 7.292115e-5;                // Earth rotation rate, rad/s
constexpr double kGM = 3.986004418e14;                 // m^3/s^2
constexpr double kGammaE = 9.7803253359;               // normal gravity at the equator, m/s^2
constexpr double kSomiglianaK = 0.00193185265241;
constexpr double kM = kOmegaE * kOmegaE * kA * kA * kB / kGM;
}  // namespace wgs84

/// The model's terms at one latitude, all from one sine and cosine: the radii M and N, normal
/// gravity, Earth rate and transport rate (tan L = sin L / cos L). The mechanization needs them
/// at two latitudes per step; with a sin, cos or tan per term its step took a quarter longer.
struct EarthAt {
  double sin_lat, cos_lat;
  double sqrt_w;    // sqrt(1 - e2 sin^2 L), shared by M, N and gamma0
  double M_m, N_m;  // meridian and prime-vertical radii of curvature

  explicit EarthAt(double lat_rad) : sin_lat(std::sin(lat_rad)), cos_lat(std::cos(lat_rad)) {
    const double w = 1.0 - wgs84::kE2 * sin_lat * sin_lat;
    sqrt_w = std::sqrt(w);
    M_m = wgs84::kA * (1.0 - wgs84::kE2) / (w * sqrt_w);
    N_m = wgs84::kA / sqrt_w;
  }

  double tan_lat() const { return sin_lat / cos_lat; }

  /// Normal gravity magnitude at ellipsoidal height h, m/s^2 (the header's gamma).
  double normal_gravity_m_s2(double height_m) const {
    using namespace wgs84;
    const double s2 = sin_lat * sin_lat;
    const double gamma0 = kGammaE * (1.0 + kSomiglianaK * s2) / sqrt_w;
    return gamma0 * (1.0 - 2.0 / kA * (1.0 + kF + kM - 2.0 * kF * s2) * height_m +
                     3.0 * height_m * height_m / (kA * kA));
  }

  /// Gravity vector in NED (plumb line along the ellipsoid normal).
  Vec3 gravity_n(double height_m) const { return Vec3(0.0, 0.0, normal_gravity_m_s2(height_m)); }

  /// Earth rate in NED: omega_ie_n = omega_e [cos L, 0, -sin L].
  Vec3 omega_ie_n() const { return Vec3(wgs84::kOmegaE * cos_lat, 0.0, -wgs84::kOmegaE * sin_lat); }

  /// Transport rate in NED: omega_en_n = [vE/(N+h), -vN/(M+h), -vE tan L/(N+h)].
  Vec3 omega_en_n(double height_m, const Vec3& vel_n) const {
    const double rn = N_m + height_m, rm = M_m + height_m;
    return Vec3(vel_n.y() / rn, -vel_n.x() / rm, -vel_n.y() * tan_lat() / rn);
  }
};

/// The same terms of one latitude, one at a time.
inline double meridian_radius_m(double lat_rad) { return EarthAt(lat_rad).M_m; }
inline double prime_vertical_radius_m(double lat_rad) { return EarthAt(lat_rad).N_m; }
inline double normal_gravity_m_s2(double lat_rad, double height_m) {
  return EarthAt(lat_rad).normal_gravity_m_s2(height_m);
}
inline Vec3 gravity_n(double lat_rad, double height_m) { return EarthAt(lat_rad).gravity_n(height_m); }
inline Vec3 omega_ie_n(double lat_rad) { return EarthAt(lat_rad).omega_ie_n(); }
inline Vec3 omega_en_n(double lat_rad, double height_m, const Vec3& vel_n) {
  return EarthAt(lat_rad).omega_en_n(height_m, vel_n);
}

}  // namespace insfusion
