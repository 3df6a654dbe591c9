# egoflow_component(NAME <name> TARGET <target> [DEPS <pkg>...])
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

# egoflow_option(<NAME> <description> <found-var>): ON if the dependency was found, unless preset.
macro(egoflow_auto_option name description found)
  if(${found})
    option(${name} "${description}" ON)
  else()
    option(${name} "${description}" OFF)
  endif()
endmacro()

# Warning (and sanitizer) flags for a compiled library of ours, without an exported link dependency.
function(egoflow_private_flags target)
  target_compile_options(${target} PRIVATE
    $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion>)
  if(EGOFLOW_SANITIZE)
    target_compile_options(${target} PRIVATE -fsanitize=address,undefined -fno-omit-frame-pointer
                           -fno-sanitize-recover=undefined)
  endif()
endfunction()
