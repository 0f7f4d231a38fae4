add_subdirectory(trocar)
