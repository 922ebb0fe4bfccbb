# Issue 9: the opponent pool (learner/opponent_pool.h).
cotrain_test(pool_test SOURCES opponent_pool_test.cc LIBS cotrain_learner)
