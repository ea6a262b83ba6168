# facecast::eval: the report type and the evaluations as library calls.
facecast_add_test(eval_report_test SOURCES report_test.cc LIBS facecast::eval)
facecast_add_test(eval_chain_test SOURCES chain_test.cc LIBS facecast::eval)
