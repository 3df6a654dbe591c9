// The smallest real use of the installed core: fit a field and check the answer.
#include <cmath>
#include <cstdio>
#include <egoflow/egoflow.hpp>
#include <vector>

int main() {
  std::vector<egoflow::MotionVector<float>> field;
  for (int r = 0; r < 10; ++r)
    for (int c = 0; c < 10; ++c) {
      egoflow::MotionVector<float> mv;
      mv.centre_px = {16.0f * c + 7.5f, 16.0f * r + 7.5f};
      mv.displacement_px = {3.0f, -2.0f};
      field.push_back(mv);
    }
  egoflow::FieldFitWorkspace<float> ws(field.size());
  const auto res =
      egoflow::fit_field_se2(egoflow::MotionFieldView<float>(field.data(), field.size(), 0.0), egoflow::RansacOptions{}, ws);
  std::printf("status %s t = (%.3f, %.3f)\n", egoflow::to_string(res.status), double(res.model.translation().x()),
              double(res.model.translation().y()));
  const bool good = res.ok() && std::abs(res.model.translation().x() - 3.0f) < 1e-3f;
  return good ? 0 : 1;
}
