// Small shared pieces of the seepdem core: the device-qualifier macro and 3-vector helpers.
//
// Every kernel in cpp/seepdem is a free inline function over plain numbers and pointers,
// marked SEEPDEM_HD, so that the same arithmetic can later be compiled for a CUDA backend.
#pragma once

#include <cmath>
#include <cstdint>

#if defined(__CUDACC__)
#define SEEPDEM_HD __host__ __device__ __forceinline__
#define SEEPDEM_INLINE __host__ __device__ __forceinline__
#elif defined(__GNUC__)
#define SEEPDEM_HD inline
#define SEEPDEM_INLINE inline __attribute__((always_inline))
#else
#define SEEPDEM_HD inline
#define SEEPDEM_INLINE inline
#endif

namespace seepdem {

constexpr double kPi = 3.14159265358979323846;

struct Vec3 {
    double x, y, z;
};

SEEPDEM_HD Vec3 operator+(Vec3 a, Vec3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
SEEPDEM_HD Vec3 operator-(Vec3 a, Vec3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
SEEPDEM_HD Vec3 operator-(Vec3 a) { return {-a.x, -a.y, -a.z}; }
SEEPDEM_HD Vec3 operator*(double s, Vec3 a) { return {s * a.x, s * a.y, s * a.z}; }
SEEPDEM_HD double dot(Vec3 a, Vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
SEEPDEM_HD Vec3 cross(Vec3 a, Vec3 b) {
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
SEEPDEM_HD double norm2(Vec3 a) { return dot(a, a); }

// Load / store / accumulate a 3-vector kept in an interleaved (N, 3) array.
SEEPDEM_HD Vec3 load3(const double* a, std::int64_t i) { return {a[3 * i], a[3 * i + 1], a[3 * i + 2]}; }
SEEPDEM_HD void store3(double* a, std::int64_t i, Vec3 v) {
    a[3 * i] = v.x;
    a[3 * i + 1] = v.y;
    a[3 * i + 2] = v.z;
}
SEEPDEM_HD void add3(double* a, std::int64_t i, Vec3 v) {
    a[3 * i] += v.x;
    a[3 * i + 1] += v.y;
    a[3 * i + 2] += v.z;
}

}  // namespace seepdem
