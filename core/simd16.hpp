// 16 float lanes as a GCC/Clang vector type: one AVX-512 register, two AVX2 ones, or four SSE
// ones on a portable build, with the few helpers the LiDAR kernels and the observation tiles
// share: splat, min/max, unaligned load, an in-register 16 x 16 transpose and a partial store.
#pragma once

#include <cstdint>
#include <cstring>
#if defined(__AVX512F__)
#include <immintrin.h>
#endif

namespace batchnav::simd {

typedef float V16 __attribute__((vector_size(64)));
typedef int32_t V16I __attribute__((vector_size(64)));
typedef uint32_t V16U __attribute__((vector_size(64)));

inline V16 splat(float x) {
  return V16{} + x;
}
inline V16 vmin(V16 a, V16 b) {
  return a < b ? a : b;
}
inline V16 vmax(V16 a, V16 b) {
  return a > b ? a : b;
}
inline V16 load16(const float* p) {
  V16 v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

// 16 vectors m[r] (row r, lane c) become their transpose in place: four rounds of the perfect
// shuffle, each rotating the 8-bit (row, lane) address left by one bit.
inline void transpose16(V16* m) {
  const V16I lo = {0, 16, 1, 17, 2, 18, 3, 19, 4, 20, 5, 21, 6, 22, 7, 23};
  const V16I hi = {8, 24, 9, 25, 10, 26, 11, 27, 12, 28, 13, 29, 14, 30, 15, 31};
  V16 t[16];
  auto round = [&](const V16* in, V16* out) {
    for (int i = 0; i < 8; ++i) {
      out[2 * i] = __builtin_shuffle(in[i], in[i + 8], lo);
      out[2 * i + 1] = __builtin_shuffle(in[i], in[i + 8], hi);
    }
  };
  round(m, t);
  round(t, m);
  round(m, t);
  round(t, m);
}

// The first n (1..16) floats of v to p: one masked store (a scalar loop would become a
// `rep movs`, tens of cycles to start).
inline void store_first(float* p, V16 v, int n) {
  if (n == 16) {
    std::memcpy(p, &v, sizeof v);
    return;
  }
#if defined(__AVX512F__)
  _mm512_mask_storeu_ps(p, __mmask16((1u << n) - 1u), __m512(v));
#else
  float tmp[16];
  std::memcpy(tmp, &v, sizeof v);
  for (int k = 0; k < n; ++k) p[k] = tmp[k];
#endif
}

}  // namespace batchnav::simd
