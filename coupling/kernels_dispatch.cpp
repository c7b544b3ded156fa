// Run-time choice between the three compiled copies of coupling/isa_kernels.cpp.
#include "coupling/kernels.h"

#include "core/kernels/isa.h"

// The per-level copies (definitions in coupling/isa_kernels.cpp).
#define MF_COUPLING_DECLARE_KERNELS(ns)                                                          \
  namespace mf::ns {                                                                              \
  void lsap_relax(const float*, const double*, const double*, double*, double*, int64_t, double,  \
                  double, int64_t*, double*, int64_t*, double*);                                  \
  void lsap_row_two_min(const float*, const double*, int64_t, double*, int64_t*, double*,         \
                        int64_t*);                                                                \
  void lsap_column_min_update(const float*, int64_t, double, double*, double*);                   \
  int64_t first_nonfinite(const float*, int64_t);                                                 \
  void sqeuclidean_rows(const float*, const float*, int64_t, int64_t, int64_t, float*);           \
  void one_minus_dot_rows(const float*, const float*, int64_t, int64_t, int64_t, float*);         \
  void argmin_rows(const float*, int64_t, int64_t, int32_t*);                                     \
  }
MF_COUPLING_DECLARE_KERNELS(isa_scalar)
MF_COUPLING_DECLARE_KERNELS(isa_avx2)
MF_COUPLING_DECLARE_KERNELS(isa_avx512)
#undef MF_COUPLING_DECLARE_KERNELS

#define MF_COUPLING_DISPATCH(fn, ...)                            \
  switch (::mf::active_isa()) {                                  \
    case ::mf::Isa::Avx512: return ::mf::isa_avx512::fn(__VA_ARGS__); \
    case ::mf::Isa::Avx2: return ::mf::isa_avx2::fn(__VA_ARGS__);     \
    default: return ::mf::isa_scalar::fn(__VA_ARGS__);           \
  }

namespace mf::kernels {

void lsap_relax(const float* cost_row, const double* v, const double* free_penalty, double* spc,
                double* path, int64_t m, double base, double row, int64_t* col_all, double* min_all,
                int64_t* col_free, double* min_free) {
  MF_COUPLING_DISPATCH(lsap_relax, cost_row, v, free_penalty, spc, path, m, base, row, col_all,
                       min_all, col_free, min_free)
}
void lsap_row_two_min(const float* cost_row, const double* v, int64_t m, double* min1, int64_t* j1,
                      double* min2, int64_t* j2) {
  MF_COUPLING_DISPATCH(lsap_row_two_min, cost_row, v, m, min1, j1, min2, j2)
}
void lsap_column_min_update(const float* cost_row, int64_t m, double row, double* col_min,
                            double* col_argmin) {
  MF_COUPLING_DISPATCH(lsap_column_min_update, cost_row, m, row, col_min, col_argmin)
}
int64_t first_nonfinite(const float* x, int64_t count) { MF_COUPLING_DISPATCH(first_nonfinite, x, count) }
void sqeuclidean_rows(const float* x, const float* yt, int64_t rows, int64_t cols, int64_t d,
                      float* cost) {
  MF_COUPLING_DISPATCH(sqeuclidean_rows, x, yt, rows, cols, d, cost)
}
void one_minus_dot_rows(const float* x, const float* yt, int64_t rows, int64_t cols, int64_t d,
                        float* cost) {
  MF_COUPLING_DISPATCH(one_minus_dot_rows, x, yt, rows, cols, d, cost)
}
void argmin_rows(const float* cost, int64_t rows, int64_t cols, int32_t* index) {
  MF_COUPLING_DISPATCH(argmin_rows, cost, rows, cols, index)
}

}  // namespace mf::kernels
