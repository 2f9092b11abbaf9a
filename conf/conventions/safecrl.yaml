# safecrl's own conventions: every module uses the default written in its config
# (docs/conventions.md). conventions=paper_code
# switches them all to what the paper's released code did.
{}
