granevo_add_tests(campaign SOURCES test_ledger.cpp test_campaign.cpp test_campaign_mpi.cpp test_campaign_selection.cpp
  LIBS granevo::campaign)
