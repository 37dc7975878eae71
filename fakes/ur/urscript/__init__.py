"""URScript for the fake controller: a lark grammar, a parser and a cooperative interpreter."""
