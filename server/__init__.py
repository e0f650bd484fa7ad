"""The JAQL Studio command line; the web server arrives with the studio."""
