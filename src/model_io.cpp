#include "model_io.hpp"

#include <list>
#include <mutex>
#include <stdexcept>
#include <utility>

#include <pinocchio/multibody.hpp>
#include <pinocchio/serialization.hpp>

namespace bracing {

void load_model_text(pinocchio::Model& model, const std::string& text) {
  try {
    model.loadFromString(text);
  } catch (const std::exception& exc) {
    throw std::invalid_argument(std::string("problem.model: not a Pinocchio text archive (") +
                                exc.what() + ")");
  }
}

std::shared_ptr<const pinocchio::Model> shared_model(const std::string& text) {
  static std::mutex mutex;
  static std::list<std::pair<std::string, std::shared_ptr<const pinocchio::Model>>> cache;
  constexpr std::size_t kKept = 8;
  {
    const std::lock_guard<std::mutex> lock(mutex);
    for (auto it = cache.begin(); it != cache.end(); ++it)
      if (it->first.size() == text.size() && it->first == text) {
        cache.splice(cache.begin(), cache, it);  // most recently used first
        return cache.front().second;
      }
  }
  auto model = std::make_shared<pinocchio::Model>();
  load_model_text(*model, text);  // outside the lock: two threads may parse the same text once each
  const std::lock_guard<std::mutex> lock(mutex);
  cache.emplace_front(text, model);
  if (cache.size() > kKept) cache.pop_back();
  return model;
}

}  // namespace bracing
