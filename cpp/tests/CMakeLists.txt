find_package(doctest REQUIRED)

add_executable(insfusion_tests
  test_main.cpp test_earth.cpp test_rotation.cpp test_jacobians.cpp test_kalman.cpp
  test_navigator.cpp test_schuler.cpp test_no_allocation.cpp test_rts.cpp test_covariance_health.cpp
  test_covariance_interval.cpp test_delayed_fixes.cpp)
target_link_libraries(insfusion_tests PRIVATE insfusion doctest::doctest)
add_test(NAME insfusion_tests COMMAND insfusion_tests)

# A consumer project that links the installed static library through find_package(insfusion):
# once against this build installed into a prefix, and, when INSFUSION_TEST_PYTHON names a
# Python with the package pip-installed, once against the copy inside the wheel.
add_test(NAME find_package_consumer
  COMMAND ${CMAKE_COMMAND}
    -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
    -DBUILD_DIR=${PROJECT_BINARY_DIR}
    -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer_work
    -DGENERATOR=${CMAKE_GENERATOR}
    -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run_consumer.cmake)
set(INSFUSION_TEST_PYTHON "" CACHE FILEPATH "Python with insfusion pip-installed, for the wheel consumer test")
if(INSFUSION_TEST_PYTHON)
  add_test(NAME find_package_consumer_wheel
    COMMAND ${CMAKE_COMMAND}
      -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
      -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer_wheel_work
      -DGENERATOR=${CMAKE_GENERATOR}
      -DPYTHON=${INSFUSION_TEST_PYTHON}
      -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run_consumer.cmake)
endif()
