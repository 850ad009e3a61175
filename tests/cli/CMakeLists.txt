# Golden CLI tests: command, expected exit status, expected output (text and JSON). The expected
# files under expected/ were produced by these commands on tests/data/golden_v1_0.svo (built by
# tests/format/test_trees.h from 25 random leaves, seed 2026, of which 23 are distinct); the
# node counts, colours and child masks in them are the ones tests/format checks by rebuilding
# that tree. tests/data/corrupt_colors.svo is the golden file with one colour byte of level 3
# flipped; truncated.svo its first 1000 bytes.
set(data ${CMAKE_CURRENT_SOURCE_DIR}/../data)
set(exp ${CMAKE_CURRENT_SOURCE_DIR}/expected)
set(work ${CMAKE_CURRENT_BINARY_DIR}/work)
file(MAKE_DIRECTORY ${work})

# svo_cli_case(name rc args... [STDOUT file] [STDERR regex] [EXISTS path] [NOT_EXISTS path])
function(svo_cli_case name rc)
  cmake_parse_arguments(C "" "STDOUT;STDERR;EXISTS;NOT_EXISTS" "ARGS" ${ARGN})
  string(REPLACE ";" "|" args "${C_ARGS}")
  add_test(NAME cli.${name} COMMAND ${CMAKE_COMMAND}
    "-DARGS=${args}" -DWORKDIR=${data} -DEXPECT_RC=${rc}
    "-DEXPECT_STDOUT=${C_STDOUT}" "-DEXPECT_STDERR=${C_STDERR}"
    "-DMUST_EXIST=${C_EXISTS}" "-DMUST_NOT_EXIST=${C_NOT_EXISTS}"
    -P ${CMAKE_CURRENT_SOURCE_DIR}/run_case.cmake)
  set_tests_properties(cli.${name} PROPERTIES LABELS cli)
endfunction()

if(TARGET svo-inspect)
  set(I $<TARGET_FILE:svo-inspect>)
  svo_cli_case(inspect.summary 0 ARGS ${I} golden_v1_0.svo STDOUT ${exp}/inspect_summary.txt)
  svo_cli_case(inspect.json 0 ARGS ${I} golden_v1_0.svo --json STDOUT ${exp}/inspect_summary.json)
  svo_cli_case(inspect.validate 0 ARGS ${I} golden_v1_0.svo --validate STDOUT ${exp}/inspect_validate.txt)
  svo_cli_case(inspect.dump_csv 0 ARGS ${I} golden_v1_0.svo --level 2 --dump STDOUT ${exp}/inspect_dump_l2.csv)
  svo_cli_case(inspect.dump_jsonl 0 ARGS ${I} golden_v1_0.svo --level 1 --dump --dump-format jsonl
    STDOUT ${exp}/inspect_dump_l1.jsonl)
  svo_cli_case(inspect.corrupt_validate 3 ARGS ${I} corrupt_colors.svo --validate
    STDERR "corrupt_colors.svo: colors section of level 3 checksum mismatch")
  svo_cli_case(inspect.truncated 3 ARGS ${I} truncated.svo STDERR "truncated.svo: file is truncated")
  svo_cli_case(inspect.not_svo 3 ARGS ${I} not_svo.txt STDERR "not_svo.txt: invalid magic number")
  svo_cli_case(inspect.missing 2 ARGS ${I} no_such_file.svo STDERR "no_such_file.svo: cannot open")
  svo_cli_case(inspect.bad_flag 1 ARGS ${I} golden_v1_0.svo --frobnicate STDERR "unknown option '--frobnicate'.*See 'svo-inspect --help'")
  svo_cli_case(inspect.level_range 1 ARGS ${I} golden_v1_0.svo --level 9 --dump STDERR "--level 9 does not exist")
  svo_cli_case(inspect.level_alone 1 ARGS ${I} golden_v1_0.svo --level 1 STDERR "only used with")
  svo_cli_case(inspect.no_input 1 ARGS ${I} STDERR "no input file")
  if(SVO_BUILD_BAKE)
    svo_cli_case(inspect.export_ply 0 ARGS ${I} golden_v1_0.svo --level 3 --export-ply ${work}/l3.ply
      EXISTS ${work}/l3.ply)
    svo_cli_case(inspect.export_vdb 0 ARGS ${I} golden_v1_0.svo --level 3 --export-vdb ${work}/l3.vdb
      EXISTS ${work}/l3.vdb)
    svo_cli_case(inspect.export_missing_dir 2 ARGS ${I} golden_v1_0.svo --level 3 --export-ply ${work}/none/l3.ply
      STDERR "none/l3.ply" NOT_EXISTS ${work}/none/l3.ply)
  endif()
endif()
