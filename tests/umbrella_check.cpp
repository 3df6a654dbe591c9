// Compiled as its own translation unit: the umbrella header needs nothing before it.
#include "egoflow/egoflow.hpp"
template class egoflow::SE2<float>;
template class egoflow::SE2<double>;
template class egoflow::Sim2<float>;
template class egoflow::Sim2<double>;
