# ctest driver: configure, build and run the consumer project with find_package(insfusion),
# against one of
#   PYTHON set:    the pip-installed package, insfusion_DIR = $(PYTHON -m insfusion --cmake-dir)
#   PYTHON unset:  the built tree installed into a scratch prefix (cmake --install)
file(REMOVE_RECURSE "${WORK_DIR}")
if(PYTHON)
  execute_process(COMMAND "${PYTHON}" -m insfusion --cmake-dir OUTPUT_VARIABLE pkg_dir
                  OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE rc)
  if(rc)
    message(FATAL_ERROR "${PYTHON} -m insfusion --cmake-dir failed: ${rc}")
  endif()
  set(locate "-Dinsfusion_DIR=${pkg_dir}")
else()
  execute_process(COMMAND "${CMAKE_COMMAND}" --install "${BUILD_DIR}" --prefix "${WORK_DIR}/prefix"
                  RESULT_VARIABLE rc)
  if(rc)
    message(FATAL_ERROR "install failed: ${rc}")
  endif()
  set(locate "-DCMAKE_PREFIX_PATH=${WORK_DIR}/prefix")
endif()
execute_process(COMMAND "${CMAKE_COMMAND}" -S "${SOURCE_DIR}/cpp/tests/consumer" -B "${WORK_DIR}/build"
                        -G "${GENERATOR}" "${locate}" -DCMAKE_BUILD_TYPE=Release
                RESULT_VARIABLE rc)
if(rc)
  message(FATAL_ERROR "configuring the consumer failed: ${rc}")
endif()
execute_process(COMMAND "${CMAKE_COMMAND}" --build "${WORK_DIR}/build" RESULT_VARIABLE rc)
if(rc)
  message(FATAL_ERROR "building the consumer failed: ${rc}")
endif()
execute_process(COMMAND "${WORK_DIR}/build/consumer" RESULT_VARIABLE rc)
if(rc)
  message(FATAL_ERROR "the consumer failed: ${rc}")
endif()
