// Per-ISA variants behind sinkhorn.h (private); sinkhorn_log_f64__avx512 is in sinkhorn__avx512.cpp.
#pragma once
#include "osmi/kernels/reference.h"

namespace osmi::kernels {

#define OSMI_SINKHORN_DECL(isa)                                                                  \
  SinkhornResult sinkhorn_log_f64__##isa(int n1, int n2, const double* a, const double* b,      \
                                         const double* cost, double reg, int max_iter,          \
                                         double tol, double* scratch);                          \
  SinkhornResult sinkhorn_log_f32__##isa(int n1, int n2, const float* a, const float* b,        \
                                         const float* cost, float reg, int max_iter, float tol, \
                                         float* scratch);                                       \
  void sinkhorn_log_batch_f64__##isa(int count, int n1, int n2, const double* a,                \
                                     const double* b, const double* cost, double reg,           \
                                     int max_iter, double tol, SinkhornResult* results,         \
                                     double* scratch);
OSMI_SINKHORN_DECL(scalar)
OSMI_SINKHORN_DECL(avx2)
OSMI_SINKHORN_DECL(avx512)
OSMI_SINKHORN_DECL(neon)
#undef OSMI_SINKHORN_DECL

}  // namespace osmi::kernels
