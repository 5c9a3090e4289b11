// libFuzzer: the .osmi loader must reject or accept any byte string without crashing, hanging or
// leaking; a model it accepts must also survive Session creation and one run (bounded in size so
// a fuzzed model cannot ask for gigabytes or hours).
#include <cstdlib>
#include <cstring>
#include <memory>
#include <new>

#include "osmi/model.h"
#include "osmi/osmi_model_generated.h"
#include "osmi/session.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // Model::from_buffer requires a 64-byte aligned image, like an mmapped file.
  void* buf = ::operator new(size ? size : 1, std::align_val_t(64));
  if (size) std::memcpy(buf, data, size);
  // The fuzzer mutates bytes behind a valid checksum too: skip it so structural checks are reached.
  osmi::LoadOptions lo;
  lo.verify_checksum = false;
  std::unique_ptr<osmi::Model> model;
  osmi::Status s = osmi::Model::from_buffer(buf, size, lo, &model);
  if (s.ok() && model->arena_bytes() <= (8u << 20)) {
    uint64_t work = 0;
    for (const osmi::fb::Tensor* t : *model->graph().tensors()) work += t->size();
    if (work <= (8u << 20) && model->graph().ops()->size() <= 256) {
      std::unique_ptr<osmi::Session> session;
      if (osmi::Session::create(*model, {}, &session).ok()) (void)session->run(nullptr);
    }
  }
  model.reset();
  ::operator delete(buf, std::align_val_t(64));
  return 0;
}
