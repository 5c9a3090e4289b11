// `osmi eval` in a build without OpenCV: the dataset's PNGs cannot be decoded, so say so plainly.
#include <stdexcept>

#include "cli/commands.h"

namespace osmi::cli {

int cmd_eval(const std::vector<std::string>&) {
  throw std::runtime_error("this osmi was built without OpenCV, so it cannot decode the dataset's images; "
                           "evaluate with a host build");
}

}  // namespace osmi::cli
