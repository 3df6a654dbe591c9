// Compiled as its own translation unit: the umbrella header needs nothing before it. CTest also
// compiles it (to an object) with g++ and clang++ at -std=c++17 -Wall -Wextra -Wpedantic -Werror, with and
// without the vector extensions (core_strict_*): every template of the core instantiated here.
#include "egoflow/egoflow.hpp"
template class egoflow::SE2<float>;
template class egoflow::SE2<double>;
template class egoflow::Sim2<float>;
template class egoflow::Sim2<double>;
template class egoflow::IntervalFit<float>;
template class egoflow::IntervalFit<double>;
template class egoflow::EgoMotionEstimator<float>;
template class egoflow::EgoMotionEstimator<double>;

namespace egoflow_umbrella_check {
template <class S>
void instantiate(egoflow::EgoMotionEstimator<S>& est, const egoflow::MotionFieldView<S>& field,
                 const egoflow::InlineVectorFieldView<S>& records, egoflow::FieldFitWorkspace<S>& ws) {
  est.update(field);
  est.update(records);
  (void)egoflow::fit_field_se2(field, egoflow::RansacOptions{}, ws);
  (void)egoflow::fit_field_sim2(records, egoflow::RansacOptions{}, ws);
}
template void instantiate<float>(egoflow::EgoMotionEstimator<float>&, const egoflow::MotionFieldView<float>&,
                                 const egoflow::InlineVectorFieldView<float>&, egoflow::FieldFitWorkspace<float>&);
template void instantiate<double>(egoflow::EgoMotionEstimator<double>&, const egoflow::MotionFieldView<double>&,
                                  const egoflow::InlineVectorFieldView<double>&, egoflow::FieldFitWorkspace<double>&);
}  // namespace egoflow_umbrella_check
