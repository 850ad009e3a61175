# Golden CLI tests: command, expected exit status, expected output (text and JSON). The expected
# files under expected/ were produced by these commands on tests/data/golden_v1_0.svo (built by
# tests/format/test_trees.h from 25 random leaves, seed 2026, of which 23 are distinct); the
# node counts, colours and child masks in them are the ones tests/format checks by rebuilding
# that tree. tests/data/corrupt_colors.svo is the golden file with one colour byte of level 3
# flipped; truncated.svo its first 1000 bytes. golden_v1_1.svo is the same tree with random slab
# bytes (format 1.1; tests/format Golden.Version1_1FileStillReads), golden_v1_2.svo that tree
# written as 1.2 (no fade sections: its dumps, fade indices from the masks, are the 1.0 file's).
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
  svo_cli_case(inspect.summary_v1_1 0 ARGS ${I} golden_v1_1.svo STDOUT ${exp}/inspect_summary_v1_1.txt)
  svo_cli_case(inspect.json_v1_1 0 ARGS ${I} golden_v1_1.svo --json STDOUT ${exp}/inspect_summary_v1_1.json)
  svo_cli_case(inspect.summary_v1_2 0 ARGS ${I} golden_v1_2.svo STDOUT ${exp}/inspect_summary_v1_2.txt)
  svo_cli_case(inspect.json_v1_2 0 ARGS ${I} golden_v1_2.svo --json STDOUT ${exp}/inspect_summary_v1_2.json)
  svo_cli_case(inspect.dump_csv_v1_2 0 ARGS ${I} golden_v1_2.svo --level 2 --dump STDOUT ${exp}/inspect_dump_l2.csv)
  svo_cli_case(inspect.dump_jsonl_v1_2 0 ARGS ${I} golden_v1_2.svo --level 1 --dump --dump-format jsonl
    STDOUT ${exp}/inspect_dump_l1.jsonl)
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
  svo_cli_case(inspect.dump_missing_dir 2 ARGS ${I} golden_v1_0.svo --level 2 --dump --output ${work}/none/d.csv
    STDERR "none/d.csv: cannot create a file" NOT_EXISTS ${work}/none/d.csv)
  if(SVO_BUILD_BAKE)
    svo_cli_case(inspect.export_ply 0 ARGS ${I} golden_v1_0.svo --level 3 --export-ply ${work}/l3.ply
      EXISTS ${work}/l3.ply)
    svo_cli_case(inspect.export_vdb 0 ARGS ${I} golden_v1_0.svo --level 3 --export-vdb ${work}/l3.vdb
      EXISTS ${work}/l3.vdb)
    svo_cli_case(inspect.export_missing_dir 2 ARGS ${I} golden_v1_0.svo --level 3 --export-ply ${work}/none/l3.ply
      STDERR "none/l3.ply" NOT_EXISTS ${work}/none/l3.ply)
  endif()
endif()

# svo-compare on the constructed images of tests/data/compare (make_images.py states the
# hand-computed answers the expected files hold: IoU 1/3, 100 pixels differing, PSNR 12.2132 dB,
# 1 hole and 1 fragment, TE_5 = 41/255 and the single pop at frame 5).
if(TARGET svo-compare)
  set(C $<TARGET_FILE:svo-compare>)
  svo_cli_case(compare.images 0 ARGS ${C} compare/a.png compare/b.png STDOUT ${exp}/compare_ab.txt)
  svo_cli_case(compare.images_json 0 ARGS ${C} compare/a.png compare/b.png --json STDOUT ${exp}/compare_ab.json)
  svo_cli_case(compare.holes 0 ARGS ${C} compare/holes.png compare/a.png STDOUT ${exp}/compare_holes.txt)
  svo_cli_case(compare.sequence 0 ARGS ${C} --seq compare/seq_I_%04d.png --reference-seq compare/seq_R_%04d.png
    STDOUT ${exp}/compare_seq.txt)
  svo_cli_case(compare.sequence_json 0 ARGS ${C} --seq compare/seq_I_%04d.png --reference-seq compare/seq_R_%04d.png
    --json STDOUT ${exp}/compare_seq.json)
  svo_cli_case(compare.alpha_coverage 0 ARGS ${C} compare/b.png compare/rgba.png STDOUT ${exp}/compare_alpha.txt)
  svo_cli_case(compare.missing 2 ARGS ${C} compare/a.png compare/none.png STDERR "svo-compare error: compare/none.png: cannot open")
  svo_cli_case(compare.not_image 3 ARGS ${C} compare/a.png not_svo.txt STDERR "not_svo.txt: not a readable image")
  svo_cli_case(compare.size 3 ARGS ${C} compare/a.png compare/seq_I_0000.png STDERR "size 16x16 differs")
  svo_cli_case(compare.one_file 1 ARGS ${C} compare/a.png STDERR "expected two images.*See 'svo-compare --help'")
  svo_cli_case(compare.bad_pattern 1 ARGS ${C} --seq compare/a.png STDERR "one %d")
  svo_cli_case(compare.bad_flag 1 ARGS ${C} compare/a.png compare/b.png --frobnicate STDERR "unknown option")
  svo_cli_case(compare.no_frames 2 ARGS ${C} --seq compare/none_%04d.png STDERR "none_0000.png: cannot open")
  svo_cli_case(compare.bad_detrend 1 ARGS ${C} --seq compare/seq_I_%04d.png --detrend 4 STDERR "odd integer")
  svo_cli_case(compare.bad_pop_floor 1 ARGS ${C} --seq compare/seq_I_%04d.png --pop-floor -1 STDERR "pop-floor needs a number")
endif()
if(TARGET svo-render)
  svo_cli_case(render.cross_fade 0 ARGS $<TARGET_FILE:svo-render> golden_v1_0.svo -o ${work}/cross_fade.png
    --width 32 --height 24 --lod 2.5 --transition cross-fade -q EXISTS ${work}/cross_fade.png)
  svo_cli_case(render.ssaa 0 ARGS $<TARGET_FILE:svo-render> golden_v1_0.svo -o ${work}/ssaa.png
    --width 32 --height 24 --ssaa 4 -q EXISTS ${work}/ssaa.png)
  svo_cli_case(render.ssaa_bad 1 ARGS $<TARGET_FILE:svo-render> golden_v1_0.svo -o ${work}/ssaa_bad.png --ssaa 9
    STDERR "--ssaa needs an integer between 1 and 8.*See 'svo-render --help'" NOT_EXISTS ${work}/ssaa_bad.png)
  svo_cli_case(render.ssaa_too_large 1 ARGS $<TARGET_FILE:svo-render> golden_v1_0.svo -o ${work}/ssaa_big.png
    --width 16384 --height 8 --ssaa 2 STDERR "renders 32768x16 samples" NOT_EXISTS ${work}/ssaa_big.png)
endif()

# scripts/demo's picture composer (scripts/demo_pictures.py) on tiny frames rendered from the
# golden file: sheet and animation sizes and contents, crop window, failure on a missing frame.
# It runs with /usr/bin/python3 (numpy and PIL: python3-numpy, python3-pil from scripts/setup).
if(TARGET svo-render)
  find_program(SVO_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH
    DOC "Python 3 with numpy and PIL for scripts/demo_pictures.py")
  if(SVO_PYTHON3)
    add_test(NAME cli.demo_pictures COMMAND ${SVO_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/demo_pictures_test.py
      $<TARGET_FILE:svo-render> ${CMAKE_CURRENT_SOURCE_DIR}/../../scripts/demo_pictures.py
      ${data}/golden_v1_0.svo ${work}/demo_pictures)
    set_tests_properties(cli.demo_pictures PROPERTIES LABELS cli)
  else()
    message(STATUS "cli.demo_pictures: no /usr/bin/python3, test not registered")
  endif()
endif()
