# Example applications of the installed svo runtime (built against the package by the install
# test, tests/install; build them yourself with -DCMAKE_PREFIX_PATH=<svo prefix>).
cmake_minimum_required(VERSION 3.20)
project(svo_examples CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(svo 0.1 REQUIRED)
add_executable(scene_budget scene_budget.cpp)
target_link_libraries(scene_budget PRIVATE svo::runtime)
