// Error reporting without exceptions on the inference path: every fallible call returns a
// Status whose message is one line naming the problem (spec §16: one-line errors).
#pragma once
#include <string>
#include <utility>

namespace osmi {

enum class StatusCode {
  kOk = 0,
  kInvalidArgument,   // bad caller input (names, sizes, NaN/Inf)
  kInvalidModel,      // model file failed verification
  kIoError,           // open/mmap/read failures
  kResourceExhausted, // arena too small, allocation failure
  kDeadlineExceeded,  // run missed its budget and the session treats that as an error
  kUnimplemented,
  kInternal,
};

class Status {
 public:
  Status() = default;
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}
  static Status Ok() { return Status(); }
  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

}  // namespace osmi
