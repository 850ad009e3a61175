// svo/runtime/version.h
// Brief (API): the version of the svo runtime these headers belong to. CMake checks at configure
// time that it matches project(svo VERSION ...), so the macros and the installed package
// (find_package(svo 0.1)) always agree.
#pragma once

#define SVO_VERSION_MAJOR 0
#define SVO_VERSION_MINOR 1
#define SVO_VERSION_PATCH 0
#define SVO_VERSION_STRING "0.1.0"
// One number for comparisons: major * 10000 + minor * 100 + patch.
#define SVO_VERSION (SVO_VERSION_MAJOR * 10000 + SVO_VERSION_MINOR * 100 + SVO_VERSION_PATCH)
