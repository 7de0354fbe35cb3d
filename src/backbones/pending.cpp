#include "frontier_seg/backbone.hpp"
#include "frontier_seg/error.hpp"
namespace frontier_seg {
std::unique_ptr<Backbone> make_mobilenetv2(const BackboneOptions&) { throw Error(ErrorKind::InvalidArgument, "", "mobilenetv2: in progress"); }
std::unique_ptr<Backbone> make_dinov2(const BackboneOptions&) { throw Error(ErrorKind::InvalidArgument, "", "dinov2: in progress"); }
}
