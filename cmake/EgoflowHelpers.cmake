# egoflow_register_component(<name> <target>)
# Registers a compiled backend as an exported component `egoflow::<name>`.
set(EGOFLOW_EXPORT_TARGETS "" CACHE INTERNAL "")
macro(egoflow_register_component name target)
  add_library(egoflow::${name} ALIAS ${target})
  set_target_properties(${target} PROPERTIES EXPORT_NAME ${name} OUTPUT_NAME egoflow_${name}
                        POSITION_INDEPENDENT_CODE ON)
  set(EGOFLOW_EXPORT_TARGETS ${EGOFLOW_EXPORT_TARGETS} ${target} CACHE INTERNAL "")
  list(APPEND EGOFLOW_COMPONENTS ${name})
  set(EGOFLOW_COMPONENTS ${EGOFLOW_COMPONENTS} PARENT_SCOPE)
endmacro()

# egoflow_auto_option(<NAME> <description> <found-var>): ON if the dependency was found, unless preset.
macro(egoflow_auto_option name description found)
  if(${found})
    option(${name} "${description}" ON)
  else()
    option(${name} "${description}" OFF)
  endif()
endmacro()

# Our warning and sanitizer flags, written once: egoflow_warnings (tests, tools) and
# egoflow_private_flags (exported libraries, which must not carry a link dependency on it) use them.
set(EGOFLOW_WARNING_FLAGS $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion>)
set(EGOFLOW_SANITIZER_FLAGS -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)

# Warning (and sanitizer) flags for a compiled library of ours, without an exported link dependency.
function(egoflow_private_flags target)
  target_compile_options(${target} PRIVATE ${EGOFLOW_WARNING_FLAGS})
  if(EGOFLOW_SANITIZE)
    target_compile_options(${target} PRIVATE ${EGOFLOW_SANITIZER_FLAGS})
  endif()
endfunction()
