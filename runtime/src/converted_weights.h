// Weights a Session converts at create into a layout its kernels read but the model file does
// not hold (the Winograd transforms of the 3x3 convs: 1.51 GB for the paper model, 0.41 GB of it
// F(4x4, 3x3), 0.14 GB for stride 2; a
// packed copy of a row-major file; an unpacked copy for reference kernels on a packed file).
// The conversion depends only on the tensor and the layout (not on the ISA or the thread count:
// the packers write the same bits), so every live Session of one Model shares one copy through
// the Model's cache, and the copy is freed with the last Session that holds it.
#pragma once
#include <cstddef>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <utility>

#include "osmi/model.h"
#include "osmi/status.h"

namespace osmi::detail {

// 64-byte aligned floats, written once by the cache's fill and read-only afterwards.
class WeightBuffer {
 public:
  explicit WeightBuffer(size_t floats);
  ~WeightBuffer();
  WeightBuffer(const WeightBuffer&) = delete;
  WeightBuffer& operator=(const WeightBuffer&) = delete;
  float* data() const { return p_; }
  size_t floats() const { return n_; }
  size_t bytes() const { return n_ * sizeof(float); }
  // SessionOptions::lock_memory, counted: munlock does not nest, so the buffer stays locked
  // until the last Session that locked it unlocks it (or frees it).
  Status lock();
  void unlock();

 private:
  float* p_ = nullptr;
  size_t n_ = 0;
  std::mutex mu_;
  int locks_ = 0;
};

class ConvertedWeightCache {
 public:
  // The buffer for (tensor, layout): the live one if a Session holds it, else a new one of
  // `floats` filled by fill(data) (under the cache's lock, so two Sessions created at once
  // convert a tensor once). May throw std::bad_alloc (Session::create reports it).
  std::shared_ptr<WeightBuffer> get(int tensor, int layout, size_t floats,
                                    const std::function<void(float*)>& fill);

 private:
  using Key = std::pair<int, int>;
  void forget(const Key& key);  // drops the entry of a buffer whose last holder let go

  std::recursive_mutex mu_;  // recursive: a failed registration in get() releases through forget()
  std::map<Key, std::weak_ptr<WeightBuffer>> entries_;
};

// The cache of `model` (model.cpp).
ConvertedWeightCache& converted_weight_cache(const Model& model);

}  // namespace osmi::detail
