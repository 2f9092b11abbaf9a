# safecrl's own conventions: every module uses the default written in its config
# (README, "Conventions: safecrl and the paper's released code"). conventions=paper_code
# switches them all to what the paper's released code did.
{}
