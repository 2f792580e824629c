# a comment
Header header
float32[] data
